# The RHC's plan solved at t0_min (topic controller/plan), sampled every dt_min over its
# horizon: u_ml_min[i] and bv_pred_ml[i] at t0_min + i * dt_min.

float64 t0_min                # when it was solved [min]
float64 dt_min                # sample spacing [min]
float64[] u_ml_min            # planned infusion rate, from the RBF expansion [mL/min]
float64[] bv_pred_ml          # predicted blood volume [mL]

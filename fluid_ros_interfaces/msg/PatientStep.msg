# One control period of the simulated patient (topic patient/step), published at t_k.
# NaN in any field: not available (the patient family has no such output; no sample was
# delivered in the period).

float64 t_min                 # sim time t_k [min], 0 at the session start
float64 true_bv_ml            # true blood volume V_B(t_k) [mL]
float64 measured_bv_ml        # the blood-volume sensor's reading at t_k [mL]
float64 delivered_ml_min      # the pump's delivered rate over [t_k, t_k + dt] [mL/min]
float64 hemorrhage_ml_min     # the bleed rate over the period [mL/min]

# the patient family's outputs at t_k (msg_docs/patients.md)
float64 plasma_ml             # plasma volume [mL]
float64 rbc_ml                # red-cell volume [mL]
float64 hematocrit            # [-], 0..1
float64 hemoglobin_g_dl       # [g/dL]
float64 interstitial_gain_ml  # interstitial volume gained since t = 0 [mL]
float64 urine_ml              # cumulative urine since t = 0 [mL]
float64 cardiac_output_l_min  # [L/min]
float64 map_mmhg              # mean arterial pressure [mmHg]

# the sensor's sample delivered in the period (msg_docs/sensors.md)
float64 sample_time_min       # when it was taken [min]; NaN: none delivered
float64 sample_value          # in the sensor's unit (mL, g/dL or hematocrit [-]); NaN: a dropout

# The observer's estimate at a control instant (topic controller/estimate).

float64 t_min                 # the control instant [min]
float64 estimate_bv_ml        # estimated blood volume [mL]
# the loss rate v-hat assumed over the horizon: a feed-forward bleed estimate plus the
# observer's unexplained net loss d-hat [mL/min]
float64 estimate_loss_ml_min

# The end of a simulated session (topic patient/session_end), published once at t_end.

float64 t_min                 # sim time of the end [min]
float64 true_bv_ml            # true blood volume at the end [mL]
float64 infused_ml            # volume the pump reported delivered over the session [mL]
float64 session_wall_s        # wall time from the first sample [s]
int32 exit_code               # 0: completed; else the patient's fault (msg_docs/topics.md)

# One control step of a controller (topic controller/decision), published with its command.
# NaN in a float64 field: not available (no measurement, no observer, no plan).

uint8 STATUS_OK = 0
uint8 STATUS_DEGRADED = 1     # the command stands, with a reason on /diagnostics
uint8 STATUS_FALLBACK = 2     # the controller's fallback command (msg_docs/ocp.md)

float64 t_min                 # the control instant t_k [min]
float64 command_ml_min        # the infusion rate commanded [mL/min]
uint8 status                  # STATUS_*
float64 compute_time_ms       # the whole controller step [ms]
float64 measurement_ml        # the measurement it acted on [mL]
bool accepted                 # the measurement passed the plausibility checks
float64 estimate_bv_ml        # the observer's blood volume [mL]
float64 estimate_loss_ml_min  # the loss rate assumed over the horizon [mL/min]
bool urgent                   # the RHC's dose-when-it-matters rule fired
float64 plan_fidelity_ml      # the RHC plan's dynamics residual [mL]
float64 solve_time_ms         # the solver call alone [ms]
bool solver_failed            # the solver failed
bool backup_solve             # a backup solver solved it
bool sample_lost              # the fallback holds for want of a sample

# A sensor's sample as the controller receives it (topic patient/sample): any sensor but the
# paper's blood-volume one, which stays std_msgs/Float64 on patient/blood_volume.

float64 t_min                 # the control instant it is delivered at [min]
float64 sample_time_min       # when it was taken [min]; NaN: no new sample this period
float64 value                 # in the sensor's unit (mL, g/dL or hematocrit [-]); NaN: a dropout

# Paper patient; two unknown bleeds that start and stop: 15 mL/min over
# minutes 10-25 and 25 mL/min over minutes 35-50, 180 min.
# The controllers are not told (model.* stays nominal; rhc.hemorrhage_estimate_ml_min = 0).
/**:
  ros__parameters:
    scenario:
      name: bleed-multi  # [-] scenario label; -
      duration_min: 180.0  # [min] session length; Grant & Mirinejad, Sec. III (60 min)
    hemorrhage:
      breakpoints_min: [10.0, 25.0, 35.0, 50.0]  # [min] start times of piecewise-constant bleeds; Grant & Mirinejad, Sec. III (no active hemorrhage)
      rates_ml_min: [15.0, 0.0, 25.0, 0.0]  # [mL/min] bleed rate v from each breakpoint on; Grant & Mirinejad, Sec. III (no active hemorrhage)

# Paper patient; an unknown 20 mL/min bleed starts at minute 20 (re-bleed
# during resuscitation), 180 min.
# The controllers are not told (model.* stays nominal; rhc.hemorrhage_estimate_ml_min = 0).
/**:
  ros__parameters:
    scenario:
      name: bleed-onset  # [-] scenario label; -
      duration_min: 180.0  # [min] session length; Grant & Mirinejad, Sec. III (60 min)
    hemorrhage:
      breakpoints_min: [20.0]  # [min] start times of piecewise-constant bleeds; Grant & Mirinejad, Sec. III (no active hemorrhage)
      rates_ml_min: [20.0]  # [mL/min] bleed rate v from each breakpoint on; Grant & Mirinejad, Sec. III (no active hemorrhage)

# Paper scenario with a total-volume cap of 25 mL/kg (1,750 mL at the
# assumed 70 kg): the paper's 'maximum permissible volume' as a cap.
# With alpha = 1.5 only 1/(1+alpha) of infused fluid stays intravascular in
# the long run, so under this cap the 5,000 mL target cannot be held: the
# variant exercises the cap, not tracking.
/**:
  ros__parameters:
    scenario:
      name: paper-capped  # [-] scenario label; -
    pump:
      volume_cap_enabled: true  # [-] enforce a total-volume cap; assumed
      volume_cap_ml: 1750.0  # [mL] total infused volume cap; Grant & Mirinejad, Sec. III (25 mL/kg) at 70 kg

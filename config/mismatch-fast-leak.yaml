# No bleed; the patient shifts fluid fast (K = 0.12 1/min) and keeps much of
# it (alpha = 0.5), 180 min. Plausible corners of K and alpha, from Hahn's review of crystalloid volume
# kinetics (Hahn 2020, Acta Anaesthesiol Scand, doi:10.1111/aas.13533): plasma volume
# expansion is 50-60 % of the infused volume while an infusion lasts and 15-20 %
# within 30 min after it ends. Here alpha in [0.5, 4] (long-run retained fraction
# 1/(1+alpha) = 67-20 %) and K in [0.02, 0.12] 1/min (redistribution e-folding time
# 50-8 min) bracket those figures; the corners are our reading, not fitted values.
# The controllers are not told (model.* stays nominal; rhc.hemorrhage_estimate_ml_min = 0).
/**:
  ros__parameters:
    scenario:
      name: mismatch-fast-leak  # [-] scenario label; -
      duration_min: 180.0  # [min] session length; Grant & Mirinejad, Sec. III (60 min)
    patient:
      K_per_min: 0.12  # [1/min] fluid-shift rate K (eq. 7); assumed (Bighamian 2016 fitted values not available here; msg_docs/parameters.md)
      alpha: 0.5  # [-] target volume ratio α (eq. 7); assumed (msg_docs/parameters.md); long-run 1/(1+α) of infused volume stays intravascular

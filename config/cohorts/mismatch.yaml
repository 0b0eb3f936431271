# Mismatch cohort: virtual patients whose fluid kinetics differ from the controllers' model
# (model.* stays the paper's K = 0.05 1/min, alpha = 1.5), with ±250 mL noise.
cohort:
  name: mismatch
  description: log-normal K and alpha around the model, log-normal initial BV, noise
  base_scenario: paper
  overrides:
    sensor.noise: uniform
  patient:
    patient.K_per_min:
      dist: lognormal
      median: 0.05
      sigma: 0.5
      lo: 0.01
      hi: 0.3
      provenance: "assumed: log-normal, sigma 0.5 of log around the nominal model; the 5-95 % range (0.022-0.11 1/min) matches the K corners read from Hahn 2020 (config/mismatch-fast-leak.yaml)"
    patient.alpha:
      dist: lognormal
      median: 1.5
      sigma: 0.5
      lo: 0.2
      hi: 8.0
      provenance: "assumed: log-normal, sigma 0.5 of log around the nominal model; 5-95 % range 0.66-3.4 (retained fraction 60-23 %), within Hahn 2020's 15-60 %"
    scenario.initial_bv_ml:
      dist: lognormal
      median: 3940.0
      sigma: 0.1
      lo: 2800.0
      hi: 4900.0
      provenance: "assumed: the paper's post-withdrawal 3,940 mL with a 10 % log-normal spread, truncated below the 5,000 mL target"

# Trauma cohort: the mismatch cohort plus an unknown bleed in half of the patients (it
# starts, lasts, stops; the controllers are not told).
cohort:
  name: trauma
  description: mismatch cohort + random unknown bleeds (probability 0.5)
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
      provenance: "assumed: as config/cohorts/mismatch.yaml"
    patient.alpha:
      dist: lognormal
      median: 1.5
      sigma: 0.5
      lo: 0.2
      hi: 8.0
      provenance: "assumed: as config/cohorts/mismatch.yaml"
    scenario.initial_bv_ml:
      dist: lognormal
      median: 3940.0
      sigma: 0.1
      lo: 2800.0
      hi: 4900.0
      provenance: "assumed: as config/cohorts/mismatch.yaml"
  bleed:
    probability: 0.5
    onset_min:
      dist: uniform
      lo: 0.0
      hi: 40.0
      provenance: "assumed: a re-bleed any time in the first 40 min of a 60-min session"
    rate_ml_min:
      dist: uniform
      lo: 5.0
      hi: 40.0
      provenance: "assumed: below u_max (58 mL/min), so the target stays reachable while it lasts"
    duration_min:
      dist: uniform
      lo: 5.0
      hi: 30.0
      provenance: "assumed: until surgical or spontaneous haemostasis"

# Nominal cohort: the paper's patient (patient = model), only the sensor noise differs
# between patients (a per-patient noise seed). Baseline for the other cohorts.
cohort:
  name: nominal
  description: paper patient, ±250 mL uniform measurement noise, per-patient noise seed
  base_scenario: paper
  overrides:
    sensor.noise: uniform

# The seed paper's first step as a calibration study: φ and β_r found by matching a Ticino-like
# drained triaxial test at 99 kPa (peak q = 4.0 σ3 at 5 % axial strain, from the paper's text:
# docs/validation/calibration-ticino-like/). 2,000 particles at the porosity reachable at that size;
# K^n and K^s/K^n at the paper's values. `grainlab calibrate studies/calibration-ticino-like.yaml --wait`
# reads the CSV next to this file and sends it.
name: calibration-ticino-like
kind: triaxial
description: φ and β_r from a Ticino-like test at 99 kPa (seed paper, Fig 2), 2,000 particles
base:
  n_particles: 2000
  seed: 1
  target_porosity: 0.4
calibrate:
  free:
    friction_angle_deg: [20, 60]
    beta_r: [0.0, 1.0]
  target:
    - confining_pressure_kpa: 99
      label: Ticino-like, from the paper's text
      csv: targets/ticino-like-99kpa.csv
      stress_unit: kPa
      strain_unit: "%"
  match: {deviatoric_stress: 1.0}
  trials: 16
  parallel: 2
  method: tpe

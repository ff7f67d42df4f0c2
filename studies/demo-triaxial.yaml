# Demo scale of the paper's Fig 2: drained triaxial at 99 kPa with and without rolling resistance.
# 1,000 particles instead of the paper's 10,000 (the box shrinks with the count, aspect kept).
name: demo-triaxial
kind: triaxial
description: Fig 2 of Zhang et al. (2014) at demo scale
base:
  n_particles: 1000
  confining_pressure_kpa: 99
sweep:
  grid:
    beta_r: [0.0, 0.2]

# Demo scale of the paper's Fig 2: drained triaxial at 99 kPa with and without rolling resistance.
# 1,000 particles instead of the paper's 10,000. At this size the loose layer along the rigid walls
# keeps the porosity above the paper's 0.373 even with frictionless compaction, so the demo aims at
# 0.41, which it reaches, in a 1:2:1 box that holds its grains at 0.1 m and that porosity
# (simulations/TRIAXIAL.md).
name: demo-triaxial
kind: triaxial
description: Fig 2 of Zhang et al. (2014) at demo scale
base:
  n_particles: 1000
  confining_pressure_kpa: 99
  target_porosity: 0.41
  sample_size_m: [1.56, 3.12, 1.56]
sweep:
  grid:
    beta_r: [0.0, 0.2]

# Fig 3 of Zhang et al. (2014) at paper scale: drained triaxial tests at three
# confining pressures, without (β_r = 0) and with (β_r = 0.2) rolling resistance.
# 10,000 particles of mean radius 0.1 m in the paper's 2.9 × 5.8 × 2.9 m box; the
# other parameters take the paper's Table 1 values (K^n 100 MPa, K^s/K^n 0.3, φ 45°,
# target porosity 0.373). Six cases; the three specimens are shared across β_r.
# Hours of YADE time on one worker: try studies/demo-triaxial.yaml first.
name: paper-triaxial-fig3
kind: triaxial
description: Fig 3 of Zhang et al. (2014), paper scale (10,000 particles)
base:
  n_particles: 10000
  axial_strain_max: 0.2
sweep:
  grid:
    confining_pressure_kpa: [99, 200, 300]
    beta_r: [0.0, 0.2]

# Calibration-style sweep at demo scale: how the contact friction angle φ and the
# rolling stiffness coefficient β_r shape the drained triaxial response at 99 kPa.
# Compare the peak deviatoric stress (case attribute peak_deviatoric_stress) and the
# dilatancy with a laboratory test to pick (φ, β_r). 4 × 4 = 16 cases, 1,000
# particles each; every case shares one specimen (φ and β_r are shearing parameters), the
# demo's (studies/demo-triaxial.yaml: the porosity reachable at this size, 0.1 m grains).
name: calibration-triaxial
kind: triaxial
description: Sweep of friction angle and rolling stiffness at 99 kPa, demo scale
base:
  n_particles: 1000
  confining_pressure_kpa: 99
  target_porosity: 0.41
  sample_size_m: [1.56, 3.12, 1.56]
  axial_strain_max: 0.2
sweep:
  grid:
    friction_angle_deg: [25, 35, 45, 55]
    beta_r: [0.0, 0.1, 0.2, 0.5]

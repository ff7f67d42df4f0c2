# The validation run of docs/validation/impact-*/ (python -m validation.impact, make
# validate-impact): Table 2 of Zhang et al. (2014), the four (R_b, V) tests x beta_r
# {0, 0.2}, at the paper's depth (3.89 m) and particle size on 7.4 m x 7.4 m (about
# 30,000 particles instead of 200,000; the smooth lateral walls are 3.7 m = 0.95
# depths from the impact point, against the paper's 2.6). One layer, shared by the
# eight cases. About an hour on a shared 2-core machine.
name: validation-impact
kind: impact
description: Table 2 / Fig 5 of Zhang et al. (2014), validation scale (7.4 x 7.4 x 3.89 m, ~30,000 particles)
base:
  layer_size_m: [7.4, 7.4, 3.89]
  projectile_density_kg_m3: 2600
  damping: 0.0
  duration_s: 0.5
sweep:
  cases:
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 10.0, beta_r: 0.0}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 10.0, beta_r: 0.2}
    - {projectile_radius_m: 0.7, impact_velocity_m_s: 10.0, beta_r: 0.0}
    - {projectile_radius_m: 0.7, impact_velocity_m_s: 10.0, beta_r: 0.2}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 20.0, beta_r: 0.0}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 20.0, beta_r: 0.2}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 16.6, beta_r: 0.0}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 16.6, beta_r: 0.2}

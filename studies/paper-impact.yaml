# Table 2 of Zhang et al. (2014) at paper scale: the four (R_b, V) tests, each
# with and without rolling resistance, on the paper's 20 m x 20 m x 3.89 m layer
# (about 200,000 particles of mean radius 0.1 m). The layer is 'packed': a periodic
# random dense packing tiled over the layer and settled under gravity, which gives
# the paper's 1605 kg/m3 in minutes where depositing 200,000 grains takes hours
# (bench/README.md, "Depositing the impact layer").
# The eight cases differ only in projectile, velocity and beta_r, none of which
# the layer depends on: the layer is deposited once and shared.
# Projectile density 2600 kg/m3 gives Table 2's E_k (68, 187, 272, 187 kJ).
name: paper-impact
kind: impact
description: Table 2 of Zhang et al. (2014), paper scale (20 x 20 x 3.89 m, ~200,000 particles)
base:
  layer_size_m: [20.0, 20.0, 3.89]
  projectile_density_kg_m3: 2600
  damping: 0.0
  duration_s: 1.0
  deposition_method: packed
sweep:
  # The cases with rolling resistance first: they are the longest (test 1 took 72 min
  # with it, 39 min without, at 214,000 grains: the projectile rebounds, and each step
  # costs more), and the two workers take the cases in this order. Run last, one of
  # them kept one worker going alone for up to half an hour at the end (bench/README.md,
  # "Full scale"). Test 3 (Fig 5) first in each half.
  cases:
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 20.0, beta_r: 0.2}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 10.0, beta_r: 0.2}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 16.6, beta_r: 0.2}
    - {projectile_radius_m: 0.7, impact_velocity_m_s: 10.0, beta_r: 0.2}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 20.0, beta_r: 0.0}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 10.0, beta_r: 0.0}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 16.6, beta_r: 0.0}
    - {projectile_radius_m: 0.7, impact_velocity_m_s: 10.0, beta_r: 0.0}

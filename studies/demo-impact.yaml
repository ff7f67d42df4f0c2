# Demo scale of the paper's Fig 5 / Table 2 tests 1 and 3: R_b = 0.5 m at 10 and
# 20 m/s, with and without rolling resistance. The layer keeps the paper's
# particle size (R_m = 0.1 m) on 4 m x 4 m x 1.2 m (about 2,700 particles
# instead of 200,000; shallow, so the rigid bottom limits the penetration).
# One layer, deposited once, shared by the four cases: about 4 minutes in all
# (0.5 s per case: the shallow layer makes the projectile rebound, so it is not
# at rest by then; the paper-depth run is docs/validation/impact-*/).
name: demo-impact
kind: impact
description: Fig 5 / Table 2 (tests 1, 3) of Zhang et al. (2014) at demo scale
base:
  layer_size_m: [4.0, 4.0, 1.2]
  projectile_radius_m: 0.5
  damping: 0.0
  duration_s: 0.5
sweep:
  grid:
    impact_velocity_m_s: [10.0, 20.0]
    beta_r: [0.0, 0.2]

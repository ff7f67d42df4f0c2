# Demo scale of the paper's Fig 5 / Table 2 tests 1 and 3: R_b = 0.5 m at 10 and
# 20 m/s, with and without rolling resistance. The layer keeps the paper's
# particle size (R_m = 0.1 m) and density (1605 kg/m3, 'packed') on 4 m x 4 m x
# 1.2 m (about 2,500 particles instead of 200,000; shallow, so the rigid bottom
# limits the penetration). One layer, made once, shared by the four cases: about
# 4 minutes in all. As in the paper, the projectile rebounds with rolling
# resistance and keeps sinking without it (0.24 m vs 0.51 m at 20 m/s); the
# paper-depth run is docs/validation/impact-*/.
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

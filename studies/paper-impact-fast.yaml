# Table 2 of Zhang et al. (2014) at paper scale, as studies/paper-impact.yaml, but at
# YADE's stable time step from the release on (fine_phase_s 0: no fine phase).
# The fine phase (a time step 0.12 of the stable one for the first 0.1 s) is there for
# the energy balance Ē only: YADE counts friction work to first order in the time step.
# Without it a case takes 2.0-2.7x fewer steps. On one 8,340-grain layer the force peaks
# and the bottom force's lag stayed within 0.5 %; at the paper's size (214,000 grains,
# the whole study through the service in 110 min on 2 cores, against 2.95 h estimated
# for paper-impact.yaml) every ordering of the paper held, and max |Ē| was 5-12 %
# instead of 2-5 % (bench/README.md, "Full scale"). For Table 2's forces and
# penetrations; Fig 5's Ē wants paper-impact.yaml.
name: paper-impact-fast
kind: impact
description: Table 2 of Zhang et al. (2014), paper scale, at the stable time step (no fine phase)
base:
  layer_size_m: [20.0, 20.0, 3.89]
  projectile_density_kg_m3: 2600
  damping: 0.0
  duration_s: 1.0
  deposition_method: packed
  fine_phase_s: 0.0
sweep:
  # The longest cases first (with rolling resistance; each ran whole at the defaults,
  # bench/README.md "Full scale"), so that no long case runs alone at the end.
  cases:
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 10.0, beta_r: 0.2}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 20.0, beta_r: 0.2}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 16.6, beta_r: 0.2}
    - {projectile_radius_m: 0.7, impact_velocity_m_s: 10.0, beta_r: 0.2}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 16.6, beta_r: 0.0}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 20.0, beta_r: 0.0}
    - {projectile_radius_m: 0.5, impact_velocity_m_s: 10.0, beta_r: 0.0}
    - {projectile_radius_m: 0.7, impact_velocity_m_s: 10.0, beta_r: 0.0}

"""Projectile impact on a deposited granular layer (paper section 4, Fig 5, Table 2).

Parameters, outputs and script of the ``impact`` kind. Method notes: simulations/IMPACT.md.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, model_validator

from .base import CaseKind, MaterialParams, Variable, renewal_steps, unit

# The paper's layer: 200,000 particles of mean radius 0.1 m in 20 m × 20 m × 3.89 m.
PAPER_LAYER_M = (20.0, 20.0, 3.89)
PAPER_PARTICLES = 200_000
MAX_PARTICLES = 400_000
# what the YADE script assumes to size the deposit (scripts/impact.py POROSITY_GUESS)
DEPOSIT_POROSITY = 0.37

Length = Annotated[float, Field(gt=0.05, le=200.0)]
# deposition_damping when not given, by deposition_method (bench/README.md, "Depositing the
# impact layer")
DEPOSITION_DAMPING = {"packed": 0.1, "accelerated": 0.7, "plain": 0.7}
# deposition_max_dt_pwave when not given, by deposition_method (bench/README.md, "The
# deposition's time step")
DEPOSITION_MAX_DT_PWAVE = {"packed": 1.0, "accelerated": 0.5, "plain": 0.5}
# the deposition's settings whose default follows deposition_method (ImpactParams._fits)
BY_METHOD = {"deposition_damping": DEPOSITION_DAMPING, "deposition_max_dt_pwave": DEPOSITION_MAX_DT_PWAVE}


def by_method(name: str, low: float, high: float, description: str):
    """A deposition setting in [low, high] whose default is BY_METHOD's for the method given
    (the schema shows the default method's, 'packed')."""
    return Field(BY_METHOD[name]["packed"], ge=low, le=high, description=description,
                 json_schema_extra=unit("1"))


def estimated_particles(layer_size_m: list[float], mean_radius_m: float, radius_spread: float) -> int:
    """Particles the layer will hold (frictionless deposit at porosity ≈ 0.37)."""
    lx, ly, h = layer_size_m
    v_mean = 4.0 / 3.0 * math.pi * mean_radius_m ** 3 * (1.0 + radius_spread ** 2)
    return int(round(lx * ly * h * (1.0 - DEPOSIT_POROSITY) / v_mean))


class ImpactParams(MaterialParams):
    """Parameters of an impact case; defaults are the paper's (Fig 5: R_b = 0.5 m, V = 20 m/s)."""

    layer_size_m: list[Length] = Field(
        list(PAPER_LAYER_M), min_length=3, max_length=3,
        description="Layer [x, y, depth]; the projectile falls at the centre of x, y. The paper's "
                    "20 × 20 × 3.89 m puts the walls 2.6 depths from the impact point. Smaller "
                    "layers keep the particle size and shrink the extent.",
        json_schema_extra=unit("m"))
    projectile_radius_m: float = Field(0.5, ge=0.05, le=5.0, description="Projectile radius (5 or 7 R_m).",
                                       json_schema_extra=unit("m", "R_b"))
    impact_velocity_m_s: float = Field(20.0, gt=0.0, le=100.0,
                                       description="Vertical velocity at release (downwards).",
                                       json_schema_extra=unit("m s-1", "V_z0"))
    projectile_density_kg_m3: float = Field(
        2600.0, ge=100.0, le=20000.0,
        description="Projectile density: 2600 gives Table 2's E_k (68 kJ for R_b = 0.5 m at 10 m/s).",
        json_schema_extra=unit("kg m-3", "ρ_b"))
    duration_s: float = Field(0.5, gt=0.0, le=10.0,
                              description="Longest simulated time after release; the run ends "
                                          "earlier when the projectile is at rest.",
                              json_schema_extra=unit("s", "T"))
    damping: float = Field(
        0.0, ge=0.0, le=0.9,
        description="Local (non-viscous) damping during the impact. 0 by default: the paper's "
                    "energy balance has no numerical damping term. It acts on the projectile "
                    "too, so it breaks the impulse balance; its work is reported in "
                    "damping_dissipation.",
        json_schema_extra=unit("1"))
    deposition_method: Literal["packed", "accelerated", "plain"] = Field(
        "packed",
        description="How the layer is made. 'packed' (default): a periodic random dense packing "
                    "of about 4000 grains (YADE's randomPeriPack) tiled over the layer, settled "
                    "under g at 0.1 rad of friction and trimmed to the depth: the paper's bulk "
                    "density, and the fastest. 'accelerated': a frictionless cloud falling under "
                    "10 g, trimmed, settled under g (denser than the paper's). 'plain': a loose "
                    "frictionless cloud falling under g (the reference, slowest). Densities and "
                    "times: IMPACT.md and bench/README.md, \"Depositing the impact layer\".")
    deposition_damping: float = by_method(
        "deposition_damping", 0.0, 0.95,
        "Local damping during the deposition only. When not given: 0.1 for 'packed' "
        "(the tiled packing flows into its gaps sooner than at 0.7, to the same "
        "density and rest), 0.7 for 'accelerated' and 'plain' (falling clouds, which "
        "0.1 leaves bouncing longer and packs denser); bench/README.md, \"Depositing the "
        "impact layer\".")
    deposition_max_dt_pwave: float = by_method(
        "deposition_max_dt_pwave", 0.05, 2.0,
        "Largest time step of the deposition, as a multiple of the P-wave time step; below it "
        "YADE's stiffness-based stepper decides. When not given: 1 for 'packed' (a dense packing "
        "that hardly falls), 0.5 for 'accelerated' and 'plain' (clouds whose grains meet fast). "
        "bench/README.md, \"The deposition's time step\".")
    deposition_renewal_steps: int = renewal_steps(2000, "during the deposition")
    impact_max_dt_pwave: float = Field(
        1.0, ge=0.05, le=2.0,
        description="Largest time step of the impact, as a multiple of the P-wave time step (and never "
                    "above record_interval_s); below it YADE's stiffness-based stepper decides. "
                    "bench/README.md, \"The impact's time step\".",
        json_schema_extra=unit("1"))
    impact_collider: Literal["fixed", "yade"] = Field(
        "fixed",
        description="The collider's margin during the impact. 'fixed': every grain's bounds enlarged by a "
                    "tenth of the smallest radius, the same for all; 'yade': YADE's default, each grain's "
                    "fitted to its speed. It decides only when the collider sorts again, not which "
                    "contacts exist. bench/README.md, \"The collider during an impact\".")
    impact_renewal_steps: int = renewal_steps(
        0, "during the impact (the contact ledger passes just before each)",
        " The default is 0: an impact does not slow down along its steps (bench/README.md, \"Renewing the "
        "contacts during an impact\").")
    contact_ledger_pass_after_fine_s: float = Field(
        1.5e-3, ge=1e-5, le=0.05,
        description="Simulated time between two passes of the contact ledger after the fine phase "
                    "(fine_phase_s). The ledger counts the bending energy of the contacts that open as "
                    "dissipated; it misses a contact that both starts and ends between two passes. "
                    "simulations/IMPACT.md; bench/README.md, \"The contact ledger\".",
        json_schema_extra=unit("s"))
    record_interval_s: float = Field(5e-4, ge=1e-5, le=5e-4,
                                     description="Largest time between two records.",
                                     json_schema_extra=unit("s", "Δt_rec"))
    fine_time_step_factor: float = Field(
        0.12, ge=0.05, le=1.0,
        description="Time step during the first fine_phase_s after release, as a fraction of the stable "
                    "one (YADE's stiffness-based stepper, at most the P-wave step). YADE counts "
                    "friction work as slip × final shear force, an error first order in the time "
                    "step, large while the grains slide fast: a finer step keeps the energy "
                    "balance Ē small (IMPACT.md); 1 takes fewer steps (bench/README.md).",
        json_schema_extra=unit("1"))
    fine_phase_s: float = Field(
        0.1, ge=0.0, le=1.0,
        description="How long after release the fine time step (fine_time_step_factor) lasts; "
                    "0: none.",
        json_schema_extra=unit("s"))

    @model_validator(mode="after")
    def _fits(self) -> "ImpactParams":
        for name, values in BY_METHOD.items():
            if name not in self.model_fields_set:
                setattr(self, name, values[self.deposition_method])
        lx, ly, h = self.layer_size_m
        d = 2.0 * self.mean_radius_m
        if h < 4.0 * d:
            raise ValueError(f"layer_size_m: the depth {h} m must be at least 4 particle diameters "
                             f"({4 * d:g} m)")
        if min(lx, ly) < 2.0 * self.projectile_radius_m + 4.0 * d:
            raise ValueError(f"layer_size_m: the layer ({lx} × {ly} m) must be wider than the "
                             f"projectile (2 × projectile_radius_m) plus 4 particle diameters")
        n = estimated_particles(self.layer_size_m, self.mean_radius_m, self.radius_spread)
        if n > MAX_PARTICLES:
            raise ValueError(f"layer_size_m: about {n} particles, more than {MAX_PARTICLES}; "
                             f"enlarge mean_radius_m or shrink the layer")
        if n < 100:
            raise ValueError(f"layer_size_m: about {n} particles, fewer than 100")
        return self


IMPACT = CaseKind(
    name="impact",
    title="Projectile impact on a granular layer",
    params_model=ImpactParams,
    script="impact.py",
    # bumped when a change moves the kind's figures (tests/goldens: make goldens)
    physics_version=1,
    dimension="time",
    coordinate="time",
    outputs={
        "time": Variable("s", "time since the projectile's release"),
        "projectile_force_z": Variable("N", "vertical contact force on the projectile, upwards (F_boul)"),
        "projectile_velocity_z": Variable("m s-1", "vertical velocity of the projectile (V_z)"),
        "projectile_penetration": Variable("m", "downward displacement of the projectile since "
                                                "first contact (Z)"),
        "bottom_force_z": Variable("N", "vertical force of the layer on the bottom, downwards (F_bot)"),
        "layer_kinetic_energy": Variable("J", "kinetic energy of the layer's grains (E_k)"),
        "dissipated_energy": Variable("J", "energy dissipated since release (E_d): friction, damping and the "
                                                "bending energy of contacts that opened"),
        "energy_balance_error": Variable("1", "relative error of the energy balance (E(t) - E(0))/E(0) (Ē)"),
    },
    summary={
        "max_projectile_force": Variable("N", "maximum of F_boul"),
        "max_bottom_force_increase": Variable("N", "maximum of ΔF_bot = F_bot - F_bot at rest"),
        "final_penetration": Variable("m", "penetration of the projectile at rest (rebounds included)"),
        "max_penetration": Variable("m", "largest penetration"),
        "time_of_max_projectile_force": Variable("s", "time of max F_boul"),
        "time_of_max_bottom_force_increase": Variable("s", "time of max ΔF_bot"),
        "bottom_force_lag": Variable("s", "onset of ΔF_bot minus onset of F_boul (5 % of their maxima)"),
        "bottom_to_projectile_force_ratio": Variable("1", "max ΔF_bot / max F_boul"),
        "impulse_balance_error": Variable("1", "(∫F_boul dt − m Δv − m g T)/(m V0), every step"),
        "impulse_balance_error_records": Variable("1", "the same from the records (trapezoid)"),
        "max_abs_energy_balance_error": Variable("1", "max |Ē|"),
        "layer_porosity": Variable("1", "porosity of the deposited layer"),
        "layer_bulk_density": Variable("kg m-3", "bulk density of the layer (paper: 1605)"),
        "layer_particle_count": Variable("1", "particles in the layer"),
    },
    specimen_fields=("layer_size_m", "seed", "mean_radius_m", "radius_spread", "particle_density_kg_m3",
                     "normal_modulus_mpa", "stiffness_ratio", "deposition_method", "deposition_damping",
                     "deposition_max_dt_pwave", "deposition_renewal_steps"),
    plots=("projectile_force_z", "projectile_velocity_z", "projectile_penetration", "bottom_force_z",
           "layer_kinetic_energy", "dissipated_energy", "energy_balance_error"),
    extras={
        "projectile_kinetic_energy": Variable("J", "kinetic energy of the projectile"),
        "strain_energy": Variable("J", "elastic energy stored in the contacts"),
        "potential_energy": Variable("J", "gravitational potential energy"),
        "friction_dissipation": Variable("J", "energy dissipated by contact friction"),
        "damping_dissipation": Variable("J", "energy dissipated by numerical damping"),
        "projectile_contacts": Variable("1", "contacts of the projectile"),
        "projectile_impulse": Variable("N s", "impulse of F_boul since release"),
        "contact_opening_bending_loss": Variable("J", "bending energy of the contacts that opened"),
        "projectile_force_onset_time": Variable("s", "onset of F_boul (5 % of its maximum)"),
        "bottom_force_onset_time": Variable("s", "onset of ΔF_bot (5 % of its maximum)"),
        "static_bottom_force": Variable("N", "F_bot at rest, before the impact"),
        "layer_weight": Variable("N", "weight of the layer"),
        "projectile_mass": Variable("kg", "mass of the projectile"),
        "projectile_kinetic_energy_at_release": Variable("J", "kinetic energy of the projectile at release"),
        "end_time": Variable("s", "time of the last record"),
        "rebound_flight_time": Variable("s", "time without contact after the first contact"),
        "first_contact_time": Variable("s", "time of the first contact"),
        "impulse_projectile_force": Variable("N s", "∫F_boul dt, every step"),
        "impulse_momentum_change_plus_weight": Variable("N s", "m Δv + m g T"),
        "final_energy_balance_error": Variable("1", "Ē at the end"),
        "initial_total_energy": Variable("J", "total energy at release, E(0)"),
        "final_dissipated_energy": Variable("J", "E_d at the end"),
        "final_friction_dissipation": Variable("J", "friction dissipation at the end"),
        "final_damping_dissipation": Variable("J", "damping dissipation at the end"),
        "final_contact_opening_bending_loss": Variable("J", "bending energy of opened contacts at the end"),
        "contacts_opened": Variable("1", "contacts that opened"),
        "contacts_made": Variable("1", "contacts that formed"),
        "contact_ledger_pass_interval_s": Variable("s", "interval of the contact ledger's passes"),
        "contact_ledger_pass_interval_after_fine_s": Variable("s", "the same after the fine phase"),
        "fine_time_step_factor": Variable("1", "time step of the fine phase / the stable one"),
        "fine_time_step_duration_s": Variable("s", "duration of the fine phase"),
        "contact_ledger_wall_time_s": Variable("s", "wall time of the contact ledger"),
        "max_layer_kinetic_energy": Variable("J", "maximum of E_k"),
        "impact_damping": Variable("1", "local damping during the impact"),
        "layer_inner_porosity": Variable("1", "porosity of the layer away from its walls"),
        "paper_bulk_density": Variable("kg m-3", "the paper's bulk density of the layer"),
        "layer_depth": Variable("m", "depth of the deposited layer"),
        "layer_deposition_wall_time_s": Variable("s", "wall time of the layer's deposition"),
        "record_interval": Variable("s", "largest interval between records"),
        "time_step_s": Variable("s", "time step"),
        "impact_iterations": Variable("1", "time steps of the impact"),
        "impact_wall_time_s": Variable("s", "wall time of the impact"),
        "particle_steps_per_s": Variable("s-1", "particles × steps per second of wall time"),
        "total_wall_time_s": Variable("s", "wall time of the run"),
    },
)

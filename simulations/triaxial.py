"""Drained triaxial test (paper section 3): parameters, outputs and script."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, ValidationError, model_validator

from . import triaxial_analysis
from .base import CaseKind, MaterialParams, Variable, error_detail, renewal_steps, unit

# The paper's specimen: 10,000 particles of mean radius 0.1 m in 2.9 m × 5.8 m × 2.9 m (y is axial).
PAPER_BOX_M = (2.9, 5.8, 2.9)
PAPER_PARTICLES = 10_000
PAPER_RADIUS_M = 0.1

BOX_LOW_M, BOX_HIGH_M = 0.01, 1000.0
Length = Annotated[float, Field(gt=BOX_LOW_M, le=BOX_HIGH_M)]
# The preparation grows or shrinks the grains until they fill the box at target_porosity; a box
# whose grains would change radius by more than this is refused. The widest change a box scaled
# from the paper's implies over the allowed porosities and spreads: the paper's own box is
# admitted (simulations/TRIAXIAL.md).
RADIUS_TOLERANCE = 0.25


def grains_volume_m3(n_particles: int, mean_radius_m: float, radius_spread: float) -> float:
    """Solid volume of n_particles grains with radii uniform in mean_radius·(1 ± radius_spread), m³."""
    return n_particles * 4.0 / 3.0 * math.pi * mean_radius_m ** 3 * (1.0 + radius_spread ** 2)


def filling_radius_m(box_m: list[float], porosity: float, n_particles: int, radius_spread: float) -> float:
    """Mean radius at which n_particles grains fill the box at the given porosity, m."""
    solid = box_m[0] * box_m[1] * box_m[2] * (1.0 - porosity)
    return (solid / grains_volume_m3(n_particles, 1.0, radius_spread)) ** (1 / 3)


class TriaxialParams(MaterialParams):
    """Parameters of a drained triaxial case; defaults are the paper's."""

    n_particles: int = Field(PAPER_PARTICLES, ge=100, le=200_000, description="Number of particles.",
                             json_schema_extra=unit("1", "N"))
    sample_size_m: list[Length] | None = Field(
        None, min_length=3, max_length=3,
        description="Specimen box [x, y, z], y axial. Left out: the paper's 2.9 × 5.8 × 2.9 m scaled "
                    "with (n_particles/10000)^(1/3) and mean_radius_m/0.1, keeping the aspect ratio. "
                    "The preparation grows or shrinks the grains until they fill the box at "
                    "target_porosity: a box in which they would end more than 25 % off mean_radius_m "
                    "is refused.",
        json_schema_extra=unit("m"))
    confining_pressure_kpa: float = Field(99.0, ge=1.0, le=10_000.0, description="Isotropic confinement σ3.",
                                          json_schema_extra=unit("kPa", "σ3"))
    target_porosity: float = Field(0.373, ge=0.3, le=0.5, description="Porosity aimed at during compaction.",
                                   json_schema_extra=unit("1", "n"))
    axial_strain_max: float = Field(0.2, ge=0.001, le=0.5, description="Axial strain at which shearing stops.",
                                    json_schema_extra=unit("1", "ε_a"))
    inertial_number: float = Field(1e-3, ge=1e-6, le=1e-2,
                                   description="I = ε̇·d·√(ρ/p): sets the axial strain rate (quasi-static ≤ 1e-3).",
                                   json_schema_extra=unit("1", "I"))
    preparation_renewal_steps: int = renewal_steps(2000, "while the specimen is prepared")
    shear_renewal_steps: int = renewal_steps(2000, "during the shear")

    @model_validator(mode="after")
    def _fill_box(self) -> "TriaxialParams":
        if self.sample_size_m is None:
            scale = (self.n_particles / PAPER_PARTICLES) ** (1 / 3) * self.mean_radius_m / PAPER_RADIUS_M
            box = [round(side * scale, 6) for side in PAPER_BOX_M]
            # the scaled box must itself be a valid sample_size_m (the case's params are re-validated)
            if not all(BOX_LOW_M < side <= BOX_HIGH_M for side in box):
                raise ValueError(f"sample_size_m: the box scaled from n_particles and mean_radius_m is {box} m, "
                                 f"outside {BOX_LOW_M} < side ≤ {BOX_HIGH_M} m; give sample_size_m, or change "
                                 "mean_radius_m")
            self.sample_size_m = box
        self._check_fill()
        return self

    def _check_fill(self) -> None:
        """Refuse a box that cannot hold the grains at mean_radius_m (or that they would rattle in)."""
        box = self.sample_size_m
        radius = filling_radius_m(box, self.target_porosity, self.n_particles, self.radius_spread)
        change = radius / self.mean_radius_m - 1.0
        if abs(change) <= RADIUS_TOLERANCE:
            return
        volume = box[0] * box[1] * box[2]
        grains = grains_volume_m3(self.n_particles, self.mean_radius_m, self.radius_spread)
        message = (
            f"the box {box} m holds {volume:.4g} m³; {self.n_particles} grains of mean_radius_m "
            f"{self.mean_radius_m:g} m (radius_spread {self.radius_spread:g}) at target_porosity "
            f"{self.target_porosity:g} need {grains / (1.0 - self.target_porosity):.4g} m³ "
            f"({grains:.4g} m³ of solid). To fill it the grains would take a mean radius of {radius:.4g} m "
            f"({change:+.1%}), beyond the ±{RADIUS_TOLERANCE:.0%} allowed; change sample_size_m, "
            "n_particles or mean_radius_m, or leave sample_size_m out to scale the paper's box")
        # located at sample_size_m, so a sweep or the form points at the box given
        raise ValidationError.from_exception_data(type(self).__name__, [
            error_detail("box_does_not_fit", message, ("sample_size_m",), box)])


TRIAXIAL = CaseKind(
    name="triaxial",
    title="Drained triaxial test",
    params_model=TriaxialParams,
    script="triaxial.py",
    # bumped when a change moves the kind's figures (tests/goldens: make goldens)
    physics_version=1,
    dimension="step",
    coordinate="axial_strain",
    outputs={
        "axial_strain": Variable("1", "axial strain (compression positive)"),
        "deviatoric_stress": Variable("Pa", "deviatoric stress q = σ1 − σ3"),
        "volumetric_strain": Variable("1", "volumetric strain 1 − V/V0 (contraction positive)"),
        "mean_stress": Variable("Pa", "mean stress p = (σ1 + 2σ3)/3"),
        "porosity": Variable("1", "porosity"),
        "coordination_number": Variable("1", "mean coordination number"),
        "inertial_number": Variable("1", "inertial number ε̇·d·√(ρ/p)"),
        "unbalanced_force": Variable("1", "unbalanced force ratio"),
    },
    summary={
        "peak_deviatoric_stress": Variable("Pa", "peak deviatoric stress"),
        "axial_strain_at_peak": Variable("1", "axial strain at the peak"),
        # computed by the service from the recorded curves (triaxial_analysis; TRIAXIAL.md, "Small-strain outputs")
        **triaxial_analysis.SUMMARY,
    },
    specimen_fields=("n_particles", "seed", "mean_radius_m", "radius_spread", "sample_size_m",
                     "particle_density_kg_m3", "normal_modulus_mpa", "stiffness_ratio",
                     "confining_pressure_kpa", "target_porosity", "damping", "preparation_renewal_steps"),
    plots=("deviatoric_stress", "volumetric_strain"),
    extras={
        "time": Variable("s", "simulated time (YADE's O.time)"),
        "lateral_strain_x": Variable("1", "lateral strain along x, 1 − w/w0 (compression positive)"),
        "lateral_strain_z": Variable("1", "lateral strain along z, 1 − d/d0 (compression positive)"),
        "peak_stress_ratio_q_over_sigma3": Variable("1", "peak q / σ3"),
        "final_deviatoric_stress": Variable("Pa", "deviatoric stress at the end of shear"),
        "final_volumetric_strain": Variable("1", "volumetric strain at the end of shear (contraction positive)"),
        "max_contraction": Variable("1", "largest volumetric strain (contraction positive)"),
        "axial_strain_at_max_contraction": Variable("1", "axial strain at the largest contraction"),
        "initial_porosity": Variable("1", "porosity at the start of shear"),
        "final_porosity": Variable("1", "porosity at the end of shear"),
        "coordination_after_consolidation": Variable("1", "mean coordination number at the start of shear"),
        "specimen_particle_count": Variable("1", "particles in the specimen"),
        "mean_radius_m": Variable("m", "mean radius of the specimen's particles"),
        "axial_strain_rate_per_s": Variable("s-1", "axial strain rate of the shear"),
        "max_inertial_number": Variable("1", "largest inertial number during shear"),
        "mean_unbalanced_force": Variable("1", "mean unbalanced force ratio during shear"),
        "shear_iterations": Variable("1", "time steps of the shear"),
        "shear_wall_time_s": Variable("s", "wall time of the shear"),
        "particle_steps_per_s": Variable("s-1", "particles × steps per second of wall time"),
        "time_step_s": Variable("s", "time step"),
        "total_wall_time_s": Variable("s", "wall time of the run"),
    },
    derive=lambda arrays, params: triaxial_analysis.small_strain_outputs(
        arrays, confining_pressure_pa=1e3 * float(params.get(
            "confining_pressure_kpa", TriaxialParams.model_fields["confining_pressure_kpa"].default))),
)

"""What every case kind declares: parameters, outputs, script, and how a case is identified.

This package is the single source of parameter definitions: the API schema, the
dashboard form, the client's offline validation and the worker all read them here.
It knows nothing of HTTP, Celery or databases.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator
from pydantic_core import InitErrorDetails, PydanticCustomError


def error_detail(kind: str, msg: str, loc: tuple, input: Any = None) -> InitErrorDetails:
    """One field error of type ``kind`` at ``loc``, for ValidationError.from_exception_data; braces in
    ``msg`` (a dict or a set in a value) are not taken for template fields."""
    return InitErrorDetails(type=PydanticCustomError(kind, msg.replace("{", "(").replace("}", ")")), loc=loc,
                            input=input)


SCRIPTS = Path(__file__).resolve().parent / "scripts"


@dataclass(frozen=True)
class Variable:
    """A result variable or summary attribute: CF ``units`` and ``long_name``."""

    units: str
    long_name: str


def _is_numeric(annotation: Any) -> bool:
    """Whether a parameter's type is a number or a list of numbers (``list[float] | None`` included)."""
    if annotation in (int, float):
        return True
    return any(_is_numeric(arg) for arg in get_args(annotation) if arg is not type(None))


def strict_number(value: Any, info: ValidationInfo, model: type[BaseModel]) -> Any:
    """Refuse booleans and strings where a parameter is a number (``true`` or ``"0.15"`` is a typo, not 1 or 0.15)."""
    annotation = model.model_fields[info.field_name].annotation
    if not _is_numeric(annotation):
        return value
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, (bool, str)):
            raise PydanticCustomError("number_type", "{wanted} is required, not {given}",
                                      {"wanted": "an integer" if annotation is int else "a number",
                                       "given": f"{type(item).__name__} {item!r}"[:60]})
    return value


def unit(u: str, symbol: str = "") -> dict[str, Any]:
    """``json_schema_extra`` for a parameter: its unit and the paper's symbol."""
    extra: dict[str, Any] = {"unit": u}
    if symbol:
        extra["symbol"] = symbol
    return extra


# the longest period between two contact renewals, in time steps
RENEWAL_STEPS_MAX = 1_000_000


def renewal_steps(default: int, during: str, more: str = "") -> Any:
    """A parameter: the time steps between two renewals of the contacts `during` a phase (0: none)."""
    return Field(default, ge=0, le=RENEWAL_STEPS_MAX, json_schema_extra=unit("1"), description=(
        f"Time steps between two renewals of the contacts {during}: every contact is made again with its "
        f"forces and moments, which keeps a long run from slowing down and changes its figures by round-off "
        f"only; 0: none.{more} bench/README.md, \"Cost growth\"."))


# the paper's mean grain radius (section 4.1; Table 1's β_r was calibrated on it)
PAPER_MEAN_RADIUS_M = 0.1
# under rolling_law 'paper' the effective alphaKr is β_r × the radius: grains this factor or more from the
# paper's get a rolling stiffness that many times the paper's for the same β_r, which is warned
ROLLING_SCALE_FACTOR = 2.0


def rolling_scale_warnings(params: dict[str, Any]) -> list[str]:
    """A warning when the `paper` rolling law's effective alphaKr = β_r·r̄ is far from what the paper ran."""
    if params.get("rolling_law", "paper") != "paper" or not params.get("beta_r") or "mean_radius_m" not in params:
        return []
    radius, beta = float(params["mean_radius_m"]), float(params["beta_r"])
    factor = radius / PAPER_MEAN_RADIUS_M
    if 1 / ROLLING_SCALE_FACTOR < factor < ROLLING_SCALE_FACTOR:
        return []
    return [f"rolling_law 'paper' scales the rolling stiffness with the grain size: mean_radius_m {radius:g} m "
            f"gives alphaKr = beta_r·r = {beta * radius:.3g}, {factor:.3g} times the {beta * PAPER_MEAN_RADIUS_M:.3g} "
            f"the same beta_r gives the paper's {PAPER_MEAN_RADIUS_M:g} m grains (simulations/ROLLING_LAW.md)"]


class MaterialParams(BaseModel):
    """The contact law and grains shared by every case kind (paper's Table 1 as defaults)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    seed: int = Field(1, ge=0, le=2**31 - 1, description="Random seed of the particle generation.",
                      json_schema_extra=unit("1"))
    mean_radius_m: float = Field(0.1, ge=1e-4, le=10.0, description="Mean particle radius.",
                                 json_schema_extra=unit("m", "R_m"))
    radius_spread: float = Field(0.25, ge=0.0, le=0.6,
                                 description="Radii are uniform in mean_radius·(1 ± radius_spread).",
                                 json_schema_extra=unit("1"))
    particle_density_kg_m3: float = Field(2600.0, ge=100.0, le=20000.0,
                                          description="Grain density (the paper's 1631 kg/m³ at porosity 0.373).",
                                          json_schema_extra=unit("kg m-3", "ρ"))
    normal_modulus_mpa: float = Field(100.0, ge=0.1, le=1e5, description="Normal local modulus.",
                                      json_schema_extra=unit("MPa", "K^n"))
    stiffness_ratio: float = Field(0.3, ge=0.0, le=1.0, description="Shear to normal modulus ratio.",
                                   json_schema_extra=unit("1", "K^s/K^n"))
    friction_angle_deg: float = Field(45.0, ge=0.0, le=89.0, description="Contact friction angle.",
                                      json_schema_extra=unit("degree", "φ"))
    beta_r: float = Field(
        0.2, ge=0.0, le=10.0, json_schema_extra=unit("1", "β_r"),
        description="Rolling stiffness coefficient (eq. 7). Under rolling_law 'paper' each grain gets YADE's "
                    "alphaKr = β_r × its radius in metres (eq. 8 rolls by a length, not an angle), so the same "
                    "β_r gives larger grains a stiffer rolling resistance: the paper's 0.2 was calibrated on "
                    "grains of 0.1 m mean radius, and a case whose grains are far from that size is warned. "
                    "Under 'yade' β_r is YADE's dimensionless alphaKr, whatever the grain size. "
                    "simulations/ROLLING_LAW.md.")
    rolling_law: Literal["paper", "yade"] = Field(
        "paper", description="'paper': β_r as eqs 6-8 define it; 'yade': β_r passed as YADE's alphaKr.")
    damping: float = Field(0.2, ge=0.0, le=0.9, description="Local (non-viscous) damping of the integrator.",
                           json_schema_extra=unit("1"))

    @field_validator("*", mode="before")
    @classmethod
    def _strict_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        return strict_number(value, info, cls)


@dataclass(frozen=True)
class CaseKind:
    """A kind of case: its parameter model, its YADE script and its result layout."""

    name: str
    title: str
    params_model: type[BaseModel]
    script: str
    dimension: str
    coordinate: str
    outputs: dict[str, Variable]
    summary: dict[str, Variable]
    specimen_fields: tuple[str, ...]
    # bumped whenever a change to the kind's script or its helpers moves a figure: part of every
    # case and specimen hash (simulations/IDENTITY.md)
    physics_version: int = 1
    plots: tuple[str, ...] = field(default=())
    # what else the script may record (arrays) or report (scalars), labelled when present: never
    # required, and neither in the study dataset nor in the dashboard's comparison table
    extras: dict[str, Variable] = field(default_factory=dict)
    # what the service computes from a run's recorded curves as it stores the case: (arrays, params) ->
    # ({name: value, None when left out}, warnings) (with_derived)
    derive: Callable[[dict[str, Any], dict[str, Any]], tuple[dict[str, Any], list[str]]] | None = None

    def with_derived(self, attrs: dict[str, Any], arrays: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
        """A run's scalars ``attrs`` with what ``derive`` computes from its ``arrays`` put in: in place of the
        script's of the same name, a value left out removed, its warnings and those of the parameters
        (rolling_scale_warnings) after the script's."""
        values, warnings = self.derive(arrays, params) if self.derive is not None else ({}, [])
        warnings = [*warnings, *rolling_scale_warnings(params)]
        out = {k: v for k, v in attrs.items() if not (k in values and values[k] is None)}
        out.update({k: v for k, v in values.items() if v is not None})
        if warnings:
            out["warnings"] = [*out.get("warnings", []), *warnings]
        return out

    @property
    def script_path(self) -> Path:
        return SCRIPTS / self.script

    def validate(self, params: dict[str, Any]) -> BaseModel:
        return self.params_model.model_validate(params)

    def case_hash(self, params: BaseModel, *, yade_version: str) -> str:
        """Canonical identity of a case: its kind, validated parameters (however they were spelled),
        the kind's physics version and the YADE version that runs it (simulations/IDENTITY.md)."""
        return canonical_hash({"kind": self.name, "params": params.model_dump(mode="json"),
                               "physics_version": self.physics_version, "yade_version": yade_version})

    def specimen_key(self, params: BaseModel) -> str:
        """What the prepared specimen (or layer) this case starts from is made of: the kind, the
        parameters in specimen_fields and the physics version. The child checks that a specimen file
        it loads carries this key (runner.write_job)."""
        values = params.model_dump(mode="json")
        prep = {name: values[name] for name in self.specimen_fields}
        return canonical_hash({"kind": self.name, "specimen": prep, "physics_version": self.physics_version})

    def specimen_hash(self, params: BaseModel, *, yade_version: str) -> str:
        """Identity of the prepared specimen (or layer) this case starts from: its key and the YADE
        version that prepares it, shared by every case that can start from it."""
        return canonical_hash({"specimen_key": self.specimen_key(params), "yade_version": yade_version})


def canonical_hash(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def allowed(model: type[BaseModel], name: str) -> str | None:
    """The allowed range or values of a parameter, as a short human sentence (for error messages)."""
    import annotated_types as at

    field = model.model_fields.get(name)
    if field is None:
        return f"known parameters: {', '.join(sorted(model.model_fields))}"
    low = high = None
    for meta in field.metadata:
        if isinstance(meta, at.Ge):
            low = f"{meta.ge} ≤ "
        elif isinstance(meta, at.Gt):
            low = f"{meta.gt} < "
        elif isinstance(meta, at.Le):
            high = f" ≤ {meta.le}"
        elif isinstance(meta, at.Lt):
            high = f" < {meta.lt}"
    unit_ = (field.json_schema_extra or {}).get("unit", "") if isinstance(field.json_schema_extra, dict) else ""
    if low or high:
        return f"{low or ''}{name}{high or ''}" + (f" ({unit_})" if unit_ and unit_ != "1" else "")
    choices = getattr(field.annotation, "__args__", None)
    if choices and all(isinstance(c, str) for c in choices):
        return "one of " + ", ".join(choices)
    return None

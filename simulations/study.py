"""The StudySpec (a base case plus a sweep) and its expansion into validated cases.

Used by the API, the dashboard's preview and the client's offline ``validate``,
so a study file is judged the same way everywhere.
"""

from __future__ import annotations

import itertools
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from . import KINDS, get_kind
from .base import allowed

DEFAULT_MAX_CASES = 1000


class Sweep(BaseModel):
    """Exactly one of ``grid`` (cartesian product), ``zip`` (taken together) or ``cases``."""

    model_config = ConfigDict(extra="forbid")

    grid: dict[str, list[Any]] | None = None
    zip: dict[str, list[Any]] | None = None
    cases: list[dict[str, Any]] | None = None

    @model_validator(mode="after")
    def _one_mode(self) -> "Sweep":
        given = [name for name in ("grid", "zip", "cases") if getattr(self, name) is not None]
        if len(given) != 1:
            raise ValueError(f"a sweep has exactly one of grid, zip or cases (got {given or 'none'})")
        table = self.grid if self.grid is not None else self.zip
        if table is not None:
            for name, values in table.items():
                if not values:
                    raise ValueError(f"sweep values of {name!r} are empty")
            if self.zip is not None and len({len(v) for v in self.zip.values()}) > 1:
                lengths = {k: len(v) for k, v in self.zip.items()}
                raise ValueError(f"zip sweep needs equal lengths, got {lengths}")
        return self

    @property
    def mode(self) -> str:
        return next(name for name in ("grid", "zip", "cases") if getattr(self, name) is not None)

    def swept(self) -> list[str]:
        """Names of the swept parameters, in the order given."""
        if self.cases is not None:
            names: dict[str, None] = {}
            for case in self.cases:
                names.update(dict.fromkeys(case))
            return list(names)
        return list((self.grid if self.grid is not None else self.zip) or {})


class StudySpec(BaseModel):
    """What a user submits: a named study of one kind, a base case and a sweep."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(..., min_length=1, max_length=200, pattern=r"^[\w .,:+()\-]+$")
    kind: str = Field(..., description=f"one of {sorted(KINDS)}")
    base: dict[str, Any] = Field(default_factory=dict, description="Parameters shared by every case.")
    sweep: Sweep | None = None
    replicates: int = Field(1, ge=1, le=100, description="Seeds per point: seed, seed+1, ...")
    rerun: bool = Field(False, description="Run again even when an identical case has finished.")
    priority: int = Field(0, ge=0, le=9, description="Higher runs first.")
    description: str = Field("", max_length=2000)

    @field_validator("kind")
    @classmethod
    def _known_kind(cls, kind: str) -> str:
        if kind not in KINDS:
            raise PydanticCustomError("unknown_kind", "unknown kind '{kind}'; allowed: {allowed}",
                                      {"kind": kind, "allowed": ", ".join(sorted(KINDS))})
        return kind

    def swept(self) -> list[str]:
        names = self.sweep.swept() if self.sweep else []
        if self.replicates > 1 and "seed" not in names:
            names = [*names, "seed"]
        return names


def _points(spec: StudySpec) -> list[tuple[dict[str, Any], dict[str, tuple]]]:
    """Each case's overrides, with where each value came from (its error location)."""
    sweep = spec.sweep
    if sweep is None:
        return [({}, {})]
    if sweep.grid is not None:
        names = list(sweep.grid)
        out = []
        for idx in itertools.product(*(range(len(sweep.grid[n])) for n in names)):
            out.append(({n: sweep.grid[n][i] for n, i in zip(names, idx)},
                        {n: ("sweep", "grid", n, i) for n, i in zip(names, idx)}))
        return out
    if sweep.zip is not None:
        length = len(next(iter(sweep.zip.values())))
        return [({n: v[i] for n, v in sweep.zip.items()}, {n: ("sweep", "zip", n, i) for n in sweep.zip})
                for i in range(length)]
    return [(dict(case), {n: ("sweep", "cases", i, n) for n in case}) for i, case in enumerate(sweep.cases)]


def count_cases(spec: StudySpec) -> int:
    """Number of cases the spec expands to, without building them."""
    sweep = spec.sweep
    if sweep is None:
        n = 1
    elif sweep.grid is not None:
        n = 1
        for values in sweep.grid.values():
            n *= len(values)
    elif sweep.zip is not None:
        n = len(next(iter(sweep.zip.values())))
    else:
        n = len(sweep.cases)
    return n * spec.replicates


def expand(spec: StudySpec, *, max_cases: int = DEFAULT_MAX_CASES) -> list[BaseModel]:
    """Validated parameter models of every case, in sweep order.

    Raises ``pydantic.ValidationError`` whose locations point into the spec
    (``base.beta_r`` or ``sweep.grid.beta_r.1``), so errors name the field given.
    """
    kind = get_kind(spec.kind)
    n = count_cases(spec)
    if n > max_cases:
        raise ValidationError.from_exception_data("StudySpec", [InitErrorDetails(
            type=PydanticCustomError("too_many_cases", "the study expands to {n} cases; at most {max} allowed",
                                     {"n": n, "max": max_cases}),
            loc=("sweep",), input=n)])
    cases: list[BaseModel] = []
    errors: dict[tuple, InitErrorDetails] = {}

    def collect(exc: ValidationError, where: dict[str, tuple]) -> None:
        for err in exc.errors():
            name = err["loc"][0] if err["loc"] else None
            loc = tuple(where.get(name, ("base", *err["loc"][:1]))) + tuple(err["loc"][1:])
            msg = err["msg"].replace("{", "(").replace("}", ")")
            errors.setdefault((loc, msg), InitErrorDetails(
                type=PydanticCustomError(err["type"], msg), loc=loc, input=err.get("input")))

    try:  # base values that every sweep point overrides must be valid too
        kind.validate(spec.base)
    except ValidationError as exc:
        collect(exc, {})
    for overrides, where in _points(spec):
        for rep in range(spec.replicates):
            raw = {**spec.base, **overrides}
            if spec.replicates > 1:
                raw["seed"] = int(raw.get("seed", kind.params_model.model_fields["seed"].default)) + rep
            try:
                cases.append(kind.validate(raw))
            except ValidationError as exc:
                collect(exc, where)
    if errors:
        raise ValidationError.from_exception_data("StudySpec", list(errors.values()))
    return cases


def field_errors(exc: Any, kind: str | None = None) -> list[dict[str, Any]]:
    """A (pydantic or FastAPI) validation error as field errors naming the allowed range."""
    model = KINDS[kind].params_model if kind in KINDS else None
    out = []
    for err in exc.errors():
        loc = [p for p in err.get("loc", ()) if p != "body"]
        entry: dict[str, Any] = {"loc": loc, "msg": err.get("msg", ""), "type": err.get("type", "")}
        name = _param_name(loc)
        if model is not None and name is not None:
            entry["allowed"] = allowed(model, name)
        elif loc and loc[0] in StudySpec.model_fields:
            entry["allowed"] = allowed(StudySpec, str(loc[0]))
        if entry.get("allowed"):
            entry["msg"] = f"{entry['msg']} (allowed: {entry['allowed']})"
        out.append(entry)
    return out


def _param_name(loc: list) -> str | None:
    """The parameter named by an error location into a StudySpec."""
    if len(loc) >= 2 and loc[0] == "base":
        return str(loc[1])
    if len(loc) >= 3 and loc[0] == "sweep" and loc[1] in ("grid", "zip"):
        return str(loc[2])
    if len(loc) >= 4 and loc[0] == "sweep" and loc[1] == "cases":
        return str(loc[3])
    return None

"""The StudySpec (a base case plus a sweep) and its expansion into validated cases.

Used by the API, the dashboard's preview and the client's offline ``validate``,
so a study file is judged the same way everywhere.
"""

from __future__ import annotations

import itertools
import json
import re
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from . import KINDS, get_kind
from . import calibration as calib
from .base import allowed, error_detail, strict_number

DEFAULT_MAX_CASES = 1000
MAX_ERRORS = 50  # field errors listed in full; the rest are counted


class StudyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """The safe YAML loader (libyaml's when present), reading ``1e-3`` as a number as YAML 1.2 does.

    PyYAML follows YAML 1.1, where a float needs a dot: ``1e-3`` would load as the string "1e-3",
    which a parameter (strictly a number) refuses.
    """


StudyLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                  re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
                                  list("-+0123456789"))
SAFE_LOADER = StudyLoader


def load_yaml(text: str) -> Any:
    """A study file's YAML text, loaded safely (no Python tags) with YAML 1.2 numbers."""
    return yaml.load(text, Loader=SAFE_LOADER)  # noqa: S506 - a safe loader: no tags for Python objects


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
        mode = given[0]
        if not getattr(self, mode):  # grid {}, zip {} or cases []: no point to sweep
            raise _error(f"an empty {mode} sweeps nothing: give at least one "
                         f"{'case' if mode == 'cases' else 'parameter with its values'}, or leave "
                         "sweep out for the base case alone", "sweep_empty", (mode,))
        table = self.grid if self.grid is not None else self.zip
        if table is not None:
            for name, values in table.items():
                if not values:
                    raise _error(f"sweep values of {name!r} are empty", "sweep_empty", (mode, name))
            if self.zip is not None and len({len(v) for v in self.zip.values()}) > 1:
                lengths = {k: len(v) for k, v in self.zip.items()}
                raise _error(f"zip sweep needs equal lengths, got {lengths}", "zip_lengths", ("zip",))
        for name, values in (self.grid or {}).items():  # a repeated value would make identical cases
            seen: dict[str, int] = {}
            for i, value in enumerate(values):
                first = seen.setdefault(_canonical(value), i)
                if first != i:
                    raise _error(f"{name!r} repeats the value {value!r} (index {first} and {i}); "
                                 "each value makes its cases once", "sweep_duplicate", ("grid", name, i))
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


def _canonical(value: Any) -> str:
    """A sweep value as text that is equal for equal numbers (``1`` and ``1.0``, ``[1, 2]`` and ``[1.0, 2.0]``)."""
    def norm(v: Any) -> Any:
        if isinstance(v, list):
            return [norm(x) for x in v]
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
    return json.dumps(norm(value), sort_keys=True, default=repr)


def _error(msg: str, kind: str, loc: tuple) -> ValidationError:
    """A one-error ValidationError at ``loc`` (relative to the model that raises it)."""
    return ValidationError.from_exception_data("StudySpec", [error_detail(kind, msg, loc)])


class StudySpec(BaseModel):
    """What a user submits: a named study of one kind, a base case and a sweep."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(..., min_length=1, max_length=200, pattern=r"^[\w .,:+()\-]+$")
    kind: str = Field(..., description=f"one of {sorted(KINDS)}")
    base: dict[str, Any] = Field(default_factory=dict, description="Parameters shared by every case.")
    sweep: Sweep | None = None
    calibrate: calib.Calibrate | None = Field(None, description=(
        "Instead of a sweep: free parameters, lab targets and a trial budget (simulations/CALIBRATION.md)."))
    replicates: int = Field(1, ge=1, le=100, description="Seeds per point: seed, seed+1, ...")
    rerun: bool = Field(False, strict=True, description="Run again even when an identical case has finished.")
    priority: int = Field(0, ge=0, le=9, description="Higher runs first.")
    description: str = Field("", max_length=2000)

    @field_validator("kind")
    @classmethod
    def _known_kind(cls, kind: str) -> str:
        if kind not in KINDS:
            raise PydanticCustomError("unknown_kind", "unknown kind '{kind}'; allowed: {allowed}",
                                      {"kind": kind, "allowed": ", ".join(sorted(KINDS))})
        return kind

    @field_validator("replicates", "priority", mode="before")
    @classmethod
    def _strict_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        return strict_number(value, info, cls)

    @model_validator(mode="after")
    def _sweep_or_calibrate(self) -> "StudySpec":
        if self.calibrate is not None and self.sweep is not None:
            raise _error("a study has a sweep or a calibrate block, not both", "calibrate_sweep", ("calibrate",))
        if self.calibrate is not None and self.replicates > 1:
            raise _error("a calibration runs one seed (give it in base); replicates are for sweeps",
                         "calibrate_replicates", ("replicates",))
        return self

    def swept(self) -> list[str]:
        if self.calibrate is not None:  # a trial's cases differ by the target's pressure alone
            return ["trial", *([calib.PRESSURE] if len(self.calibrate.target) > 1 else [])]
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
    """Number of cases the spec expands to (a calibration: when all its trials have run), without building them."""
    sweep = spec.sweep
    if spec.calibrate is not None:
        return spec.calibrate.trials * len(spec.calibrate.target)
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
    if spec.calibrate is not None:
        return _check_calibration(spec, kind, max_cases)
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
            errors.setdefault((loc, msg), error_detail(err["type"], msg, loc, err.get("input")))

    try:  # base values that every sweep point overrides must be valid too
        kind.validate(spec.base)
    except ValidationError as exc:
        collect(exc, {})
    identities: dict[str, int] = {}
    for point, (overrides, where) in enumerate(_points(spec)):
        raw = {**spec.base, **overrides}
        try:  # the point itself first: replicate seeds are counted from its validated seed
            case = kind.validate(raw)
        except ValidationError as exc:
            collect(exc, where)
            continue
        seed = case.seed
        for rep in range(spec.replicates):
            if rep:
                try:
                    case = kind.validate({**raw, "seed": seed + rep})
                except ValidationError:  # only the seed differs from the valid point: it is out of range
                    msg = (f"{spec.replicates} replicates count seeds from {seed} to {seed + spec.replicates - 1}, "
                           f"past the range of seed ({allowed(kind.params_model, 'seed')})")
                    errors.setdefault((("replicates",), "replicate_seed"),
                                      error_detail("replicate_seed", msg, ("replicates",), spec.replicates))
                    break
            # identical cases (repeated zip positions or cases, replicate seeds meeting a swept
            # seed) would run twice and give the dataset a repeated coordinate
            first = identities.setdefault(case.model_dump_json(), len(cases))
            if first != len(cases):
                loc = _point_loc(spec, point)
                msg = (f"case {len(cases)} is identical to case {first} ({_describe(spec, cases[first])}); "
                       "each case is given once")
                if spec.replicates > 1:
                    msg += "; replicates add the seeds seed+1, ..."
                errors.setdefault((loc, "sweep_duplicate"),  # once per point
                                  error_detail("sweep_duplicate", msg, loc, overrides))
            cases.append(case)
    if errors:
        raise ValidationError.from_exception_data("StudySpec", list(errors.values()))
    return cases


def _check_calibration(spec: StudySpec, kind, max_cases: int) -> list[BaseModel]:
    """A calibration's block and base checked, and no case: its trials are proposed as it runs
    (workers/calibration.py). The base must make valid cases at every target's pressure."""
    errors = calib.check(spec.calibrate, kind, spec.base, max_cases=max_cases)
    if not errors:
        lows = {name: b.low for name, b in spec.calibrate.free.items()}
        for raw in calib.trial_cases(spec.calibrate, spec.base, lows):
            try:
                kind.validate(raw)
            except ValidationError as exc:
                for err in exc.errors():
                    loc = ("base", *err["loc"])
                    errors.append(error_detail(err["type"], err["msg"].replace("{", "(").replace("}", ")"), loc,
                                               err.get("input")))
                break
    if errors:
        raise ValidationError.from_exception_data("StudySpec", errors)
    return []


def _point_loc(spec: StudySpec, point: int) -> tuple:
    """Where sweep point ``point`` was given: ``sweep.cases.3``, ``sweep.zip`` or ``sweep.grid``."""
    mode = spec.sweep.mode if spec.sweep else None
    if mode == "cases":
        return ("sweep", "cases", point)
    return ("sweep", mode) if mode else ("replicates",)


def _describe(spec: StudySpec, case: BaseModel) -> str:
    values = case.model_dump(mode="json")
    # a swept name no case knows (a point refused for it) is not among a valid case's values
    return ", ".join(f"{name}={values[name]}" for name in spec.swept() if name in values) or "the base case"


def field_errors(exc: Any, kind: str | None = None) -> list[dict[str, Any]]:
    """A (pydantic or FastAPI) validation error as field errors naming the allowed range."""
    model = KINDS[kind].params_model if kind in KINDS else None
    out = []
    errors = exc.errors()
    for err in errors[:MAX_ERRORS]:
        loc = [p for p in err.get("loc", ()) if p != "body"]
        entry: dict[str, Any] = {"loc": loc, "msg": err.get("msg", ""), "type": err.get("type", "")}
        name = _param_name(loc)
        if model is not None and name is not None:
            entry["allowed"] = allowed(model, name)
        elif len(loc) >= 2 and loc[0] == "calibrate" and loc[1] in calib.Calibrate.model_fields:
            entry["allowed"] = allowed(calib.Calibrate, str(loc[1]))
        elif loc and loc[0] in StudySpec.model_fields:
            entry["allowed"] = allowed(StudySpec, str(loc[0]))
        if entry.get("allowed"):
            entry["msg"] = f"{entry['msg']} (allowed: {entry['allowed']})"
        out.append(entry)
    if len(errors) > MAX_ERRORS:  # a body of thousands of unknown keys gets the first errors and a count
        out.append({"loc": [], "type": "too_many_errors",
                    "msg": f"{len(errors) - MAX_ERRORS} more errors not listed (the first {MAX_ERRORS} are)"})
    return out


def _param_name(loc: list) -> str | None:
    """The parameter named by an error location into a StudySpec."""
    if len(loc) >= 2 and loc[0] == "base":
        return str(loc[1])
    if len(loc) >= 3 and loc[0] == "sweep" and loc[1] in ("grid", "zip"):
        return str(loc[2])
    if len(loc) >= 4 and loc[0] == "sweep" and loc[1] == "cases":
        return str(loc[3])
    if len(loc) >= 3 and loc[0] == "calibrate" and loc[1] == "free":
        return str(loc[2])
    return None

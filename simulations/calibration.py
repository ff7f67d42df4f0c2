"""Calibration studies: a StudySpec's ``calibrate`` block, the cases a trial runs and the misfit it scores.

A calibration searches a box of free parameters for the values whose triaxial curves best match one
or more lab tests (targets), each at its own confining pressure (simulations/CALIBRATION.md). This
module is the domain part: what a valid block is, which cases a trial runs, how a trial is scored.
Proposing trials (the optimiser) and storing them belong to workers/ and storage/.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails

from .base import CaseKind, error_detail

AXIS = "axial_strain"
CURVES = ("deviatoric_stress", "volumetric_strain")  # matched against the target's axial strain
KINDS_CALIBRATED = ("triaxial",)
PRESSURE = "confining_pressure_kpa"  # each target's own: the trial's cases differ by it alone
METHODS = ("tpe", "random")
SIGNIFICANT = 4  # proposed values are rounded to this many significant digits (identical trials share a hash)
MIN_POINTS = 3
STRESS_UNITS = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6}
STRAIN_UNITS = {"1": 1.0, "%": 0.01}


class Bounds(BaseModel):
    """A free parameter's search interval: ``[low, high]``, ``[low, high, "log"]`` or ``{low, high, log}``."""

    model_config = ConfigDict(extra="forbid")

    low: float
    high: float
    log: bool = False

    @model_validator(mode="before")
    @classmethod
    def _from_list(cls, value: Any) -> Any:
        if isinstance(value, (list, tuple)):
            if len(value) == 2:
                return {"low": value[0], "high": value[1]}
            if len(value) == 3 and value[2] in ("log", "linear"):
                return {"low": value[0], "high": value[1], "log": value[2] == "log"}
            raise ValueError('bounds are [low, high], [low, high, "log"] or {low, high, log}')
        return value

    @model_validator(mode="after")
    def _ordered(self) -> "Bounds":
        if not self.low < self.high:
            raise ValueError(f"low ({self.low:g}) must be below high ({self.high:g})")
        if self.log and self.low <= 0:
            raise ValueError(f"a log scale needs low > 0 (got {self.low:g})")
        return self


class CsvCurves(BaseModel):
    """A target's curves as CSV text, read with the dashboard overlay's rules and these units."""

    model_config = ConfigDict(extra="forbid")

    text: str = Field(..., min_length=1, max_length=500_000)
    stress_unit: Literal["Pa", "kPa", "MPa"] = Field(..., description="unit of the deviatoric stress column")
    strain_unit: Literal["1", "%"] = Field(..., description="unit of the strain columns: 1 (a fraction) or %")


class Target(BaseModel):
    """One lab test: its confining pressure, its curves (against axial strain) and/or scalars."""

    model_config = ConfigDict(extra="forbid")

    confining_pressure_kpa: float = Field(..., ge=1.0, le=10_000.0)
    label: str = Field("", max_length=200)
    curves: dict[str, list[float]] | None = Field(
        None, description=f"{AXIS} and any of {', '.join(CURVES)}, equal lengths, SI units (Pa, strain as 1)")
    csv: CsvCurves | str | None = Field(None, description="the curves as CSV text with its units")
    scalars: dict[str, float] = Field(default_factory=dict, description="summary values, e.g. youngs_modulus (Pa)")

    @model_validator(mode="after")
    def _read_curves(self) -> "Target":
        if self.csv is not None:
            if self.curves is not None:
                raise _located("give curves or csv, not both", "csv")
            if isinstance(self.csv, str):
                raise _located(f"csv {self.csv[:80]!r} names a file the service cannot read: `grainlab calibrate "
                               "FILE` reads it next to the study file, or give csv as (text, stress_unit, "
                               "strain_unit)", "csv")
            try:
                self.curves = parse_csv(self.csv.text, STRESS_UNITS[self.csv.stress_unit],
                                        STRAIN_UNITS[self.csv.strain_unit])
                check_curves(self.curves)
            except ValueError as exc:
                raise _located(f"the CSV does not give usable curves: {exc}", "csv", "text") from None
            self.csv = None
        elif self.curves is not None:
            try:
                check_curves(self.curves)
            except ValueError as exc:
                raise _located(str(exc), "curves") from None
        return self

    def names(self) -> set[str]:
        """The quantities this target can be matched on."""
        return {n for n in (self.curves or {}) if n != AXIS} | set(self.scalars)


def _located(msg: str, *loc: Any):
    """A one-error ValidationError at ``loc`` within the model that raises it."""
    return ValidationError.from_exception_data("Target", [error_detail("target_curves", msg, loc)])


class Calibrate(BaseModel):
    """Instead of a sweep: trials proposed by an optimiser until ``trials`` have run."""

    model_config = ConfigDict(extra="forbid")

    free: dict[str, Bounds] = Field(..., min_length=1, max_length=8,
                                    description="parameters searched, with their bounds")
    target: list[Target] = Field(..., min_length=1, max_length=10, description="lab tests to match")
    match: dict[str, float] = Field(..., min_length=1, description=(
        f"weights (> 0) of the matched quantities: curves ({', '.join(CURVES)}) and summary scalars"))
    trials: int = Field(..., ge=2, le=1000, description="trials in all (each runs one case per target)")
    parallel: int | None = Field(None, ge=1, le=64, description=(
        "trials in flight at once; left out: the live workers' slots"))
    method: Literal["tpe", "random"] = Field("tpe", description=(
        "tpe: Optuna's tree-structured Parzen estimator (multivariate); random: uniform random search"))
    seed: int = Field(0, ge=0, le=2**31 - 1, description="the optimiser's random seed")

    @model_validator(mode="after")
    def _weights(self) -> "Calibrate":
        for name, weight in self.match.items():
            if not (math.isfinite(weight) and 0 < weight <= 1000):
                raise ValueError(f"match weight of {name!r} must be in 0 < weight ≤ 1000 (got {weight!r})")
        return self

    def top_strain(self) -> float:
        """The largest axial strain any target's curves reach."""
        return max((max(t.curves[AXIS]) for t in self.target if t.curves), default=0.0)


def check(calibrate: Calibrate, kind: CaseKind, base: dict[str, Any], *, max_cases: int) -> list[InitErrorDetails]:
    """What the block gets wrong for this kind and base, as field errors located in the StudySpec."""
    errors: list[InitErrorDetails] = []

    def fail(kind_: str, msg: str, *loc: Any) -> None:
        errors.append(error_detail(kind_, msg, loc))

    if kind.name not in KINDS_CALIBRATED:
        fail("calibrate_kind", f"calibration studies are of the kind {', '.join(KINDS_CALIBRATED)} "
             f"(lab curves against axial strain); this study is {kind.name}", "calibrate")
        return errors
    model = kind.params_model
    for name, bounds in calibrate.free.items():
        field = model.model_fields.get(name)
        if field is None or field.annotation not in (float, int):
            fail("free_unknown", f"{name!r} is not a numeric parameter of {kind.name} "
                 f"({', '.join(n for n, f in model.model_fields.items() if f.annotation is float)})",
                 "calibrate", "free", name)
            continue
        if name == PRESSURE:
            fail("free_pressure", f"{PRESSURE} is set by each target", "calibrate", "free", name)
            continue
        for end in ("low", "high"):
            value = getattr(bounds, end)
            if field.annotation is int and value != int(value):
                fail("free_bounds", f"{name} is an integer: {end} {value:g} is not", "calibrate", "free", name, end)
            try:
                model.model_validate({**base, name: int(value) if field.annotation is int else value})
            except Exception:  # noqa: BLE001 - any refusal of the bound itself (the base is checked apart)
                fail("free_bounds", f"{end} bound {value:g} of {name} is outside its range",
                     "calibrate", "free", name, end)
    for name in set(calibrate.free) & set(base):
        fail("free_in_base", f"{name} is free: leave it out of base", "base", name)
    if PRESSURE in base:
        fail("pressure_in_base", f"{PRESSURE} is each target's own: give it in calibrate.target", "base", PRESSURE)
    known = set(CURVES) | set(kind.summary) | set(kind.extras)
    for name in calibrate.match:
        if name not in known:
            fail("match_unknown", f"{name!r} is neither a curve ({', '.join(CURVES)}) nor a summary value of "
                 f"{kind.name}", "calibrate", "match", name)
        elif not any(name in t.names() for t in calibrate.target):
            fail("match_missing", f"no target gives {name!r}", "calibrate", "match", name)
    for i, target in enumerate(calibrate.target):
        if not target.names() & set(calibrate.match):
            fail("target_unmatched", f"target {i} has none of the matched quantities "
                 f"({', '.join(calibrate.match)})", "calibrate", "target", i)
        for name in target.scalars:
            if name not in set(kind.summary) | set(kind.extras):
                fail("scalar_unknown", f"{name!r} is not a summary value of {kind.name}",
                     "calibrate", "target", i, "scalars", name)
    pressures = [t.confining_pressure_kpa for t in calibrate.target]
    if len(set(pressures)) != len(pressures):
        fail("target_duplicate", f"targets repeat a confining pressure ({pressures}); one target per pressure",
             "calibrate", "target")
    top = calibrate.top_strain()
    if "axial_strain_max" in base and top > float(base["axial_strain_max"]):
        fail("strain_short", f"the cases stop at axial_strain_max {base['axial_strain_max']}, below the targets' "
             f"largest axial strain {top:g}; raise it or leave it out (then it is {top:g})",
             "base", "axial_strain_max")
    n = calibrate.trials * len(calibrate.target)
    if n > max_cases:
        fail("too_many_cases", f"{calibrate.trials} trials × {len(calibrate.target)} targets are {n} cases; "
             f"at most {max_cases} allowed", "calibrate", "trials")
    return errors


def trial_cases(calibrate: Calibrate, base: dict[str, Any], values: dict[str, float]) -> list[dict[str, Any]]:
    """The raw parameters of a trial's cases, one per target, in target order."""
    raw = {**base, **values}
    if "axial_strain_max" not in base and calibrate.top_strain() > 0:  # shear as far as the targets go
        raw["axial_strain_max"] = round_up(calibrate.top_strain())
    return [{**raw, PRESSURE: t.confining_pressure_kpa} for t in calibrate.target]


def round_up(value: float, digits: int = 3) -> float:
    return math.ceil(value * 10**digits - 1e-9) / 10**digits


def rounded(value: float, bounds: Bounds, integer: bool = False) -> float | int:
    """A proposed value to SIGNIFICANT digits, kept inside its bounds."""
    if integer:
        return int(min(max(round(value), bounds.low), bounds.high))
    digits = SIGNIFICANT - 1 - math.floor(math.log10(abs(value))) if value else SIGNIFICANT
    return min(max(round(value, digits), bounds.low), bounds.high)


# ---------- the misfit ----------

def curve_misfit(axis: np.ndarray, target: np.ndarray, sim_axis: np.ndarray, sim: np.ndarray) -> float:
    """RMS difference of a simulated curve (interpolated at the target's strains) from the target's,
    over the target's largest absolute value: 0 is a perfect match, 0.1 a 10 % RMS misfit."""
    order = np.argsort(sim_axis, kind="stable")
    at = np.interp(axis, sim_axis[order], sim[order])
    scale = float(np.max(np.abs(target))) or 1.0
    return float(np.sqrt(np.mean((at - target) ** 2)) / scale)


def scalar_misfit(target: float, sim: float) -> float:
    """Relative difference of a simulated summary value from the target's."""
    return abs(sim - target) / (abs(target) or 1.0)


def misfit(calibrate: Calibrate, runs: list[tuple[dict[str, np.ndarray], dict[str, Any]]]) -> tuple[float, list]:
    """A trial's misfit from its runs (curves and summary, in target order): the weighted mean of every
    matched quantity's misfit over every target (CALIBRATION.md), and each target's parts."""
    total = weights = 0.0
    parts = []
    for target, (curves, summary) in zip(calibrate.target, runs):
        part: dict[str, Any] = {PRESSURE: target.confining_pressure_kpa}
        for name, weight in calibrate.match.items():
            if target.curves and name in target.curves:
                value = curve_misfit(np.asarray(target.curves[AXIS]), np.asarray(target.curves[name]),
                                     np.asarray(curves[AXIS]), np.asarray(curves[name]))
            elif name in target.scalars:
                sim = summary.get(name)
                if not isinstance(sim, (int, float)) or not math.isfinite(sim):
                    raise ValueError(f"the run reports no {name}")
                value = scalar_misfit(target.scalars[name], float(sim))
            else:
                continue
            part[name] = round(value, 6)
            total += weight * value
            weights += weight
        parts.append(part)
    return total / weights, parts


# ---------- target curves ----------

def check_curves(curves: dict[str, list[float]]) -> None:
    """Refuse curves the misfit cannot use: unknown names, no axial strain, unequal lengths, too few
    points, strain not increasing, NaN."""
    unknown = set(curves) - {AXIS, *CURVES}
    if unknown:
        raise ValueError(f"unknown curves {sorted(unknown)}; known: {AXIS}, {', '.join(CURVES)}")
    if AXIS not in curves:
        raise ValueError(f"curves need {AXIS}")
    if len(curves) < 2:
        raise ValueError(f"curves need at least one of {', '.join(CURVES)} beside {AXIS}")
    lengths = {name: len(values) for name, values in curves.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"curves of unequal lengths: {lengths}")
    if lengths[AXIS] < MIN_POINTS:
        raise ValueError(f"curves need at least {MIN_POINTS} points (got {lengths[AXIS]})")
    for name, values in curves.items():
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{name} holds a NaN or infinite value")
    strain = curves[AXIS]
    bad = next((i for i in range(1, len(strain)) if not strain[i] > strain[i - 1]), None)
    if bad is not None:
        raise ValueError(f"{AXIS} must increase: point {bad} ({strain[bad]:g}) follows {strain[bad - 1]:g}")
    if strain[0] < 0:
        raise ValueError(f"{AXIS} starts below 0 ({strain[0]:g}): compression is positive")


# the dashboard overlay's column patterns (web/static/study.js, parseCsv), in the same order
_PATTERNS = {
    AXIS: [r"axial", r"^eps_?a", r"^ea$", r"strain_?a"],
    "deviatoric_stress": [r"deviat", r"^q\b", r"^q$", r"stress"],
    "volumetric_strain": [r"vol", r"^eps_?v", r"^ev$"],
}


def parse_csv(text: str, stress_factor: float, strain_factor: float) -> dict[str, list[float]]:
    """Curves from CSV text by the dashboard overlay's rules: ``#`` lines and blank lines skipped; the
    first line's delimiter (``,``, ``;``, tab, else whitespace); a header row when the first row is
    not all numbers, its columns found by name; otherwise axial strain, deviatoric stress and
    volumetric strain in that order. Values are scaled to SI by the factors."""
    lines = [line.strip() for line in text.splitlines()]
    lines = [line for line in lines if line and not line.startswith("#")]
    if not lines:
        raise ValueError("the CSV is empty")
    delim = next((d for d in (",", ";", "\t") if d in lines[0]), None)
    rows = [[cell.strip().strip('"') for cell in (line.split(delim) if delim else line.split())] for line in lines]

    def number(cell: str) -> float | None:
        try:
            value = float(cell)
        except ValueError:
            return None
        return value if math.isfinite(value) else None

    header = None
    if not all(number(c) is not None for c in rows[0]):
        header = [h.lower() for h in rows.pop(0)]
    index = [0, 1, 2]
    if header:
        index = [next((j for j, h in enumerate(header) if any(re.search(p, h) for p in pats)), -1)
                 for pats in _PATTERNS.values()]
        if index[0] < 0 or index[1] < 0:
            raise ValueError(f"no axial strain / deviatoric stress column in the header ({', '.join(header)})")
    columns: dict[str, list[float]] = {name: [] for name in _PATTERNS}
    for i, row in enumerate(rows):
        values = [number(row[j]) if 0 <= j < len(row) else None for j in index]
        if values[0] is None or values[1] is None:
            raise ValueError(f"row {i + 1 + (header is not None)} is not numeric: {', '.join(row)}")
        for name, value in zip(columns, values):
            columns[name].append(math.nan if value is None else value)
    if all(math.isnan(v) for v in columns["volumetric_strain"]):
        del columns["volumetric_strain"]
    factors = {AXIS: strain_factor, "deviatoric_stress": stress_factor, "volumetric_strain": strain_factor}
    return {name: [v * factors[name] for v in values] for name, values in columns.items()}


UNIT_KEYS = ("stress_unit", "strain_unit")  # a target's units of its csv file, in the study file beside csv
UNITS_HELP = "stress_unit: Pa, kPa or MPa; strain_unit: 1 or %"


def inline_targets(data: dict[str, Any], folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The spec with each calibration target whose ``csv`` names a file (relative to ``folder``, the
    study file's) given that file's text and its units instead, as the API takes it:
    ``csv: {text, stress_unit, strain_unit}``; the units come from the target's own ``stress_unit``
    and ``strain_unit`` keys, which are then removed. ValueError naming the target if one is missing
    or the file cannot be read. The input is not changed."""
    block = data.get("calibrate")
    if not isinstance(block, dict) or not isinstance(block.get("target"), list):
        return data
    targets = []
    for i, target in enumerate(block["target"]):
        if not isinstance(target, dict) or not isinstance(target.get("csv"), str):
            targets.append(target)
            continue
        where = f"calibrate.target.{i}"
        if "confining_pressure_kpa" in target:
            where += f" (confining_pressure_kpa {target['confining_pressure_kpa']})"
        missing = [k for k in UNIT_KEYS if target.get(k) in (None, "")]
        if missing:
            raise ValueError(f"{where}: csv {target['csv']!r} needs {' and '.join(missing)} beside it, the units "
                             f"of its columns ({UNITS_HELP})")
        path = Path(folder) / target["csv"]
        try:
            text = path.read_text(encoding="utf-8-sig")  # a spreadsheet's BOM is no part of the header
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"{where}: cannot read the csv file {path}: {getattr(exc, 'strerror', None) or exc}") \
                from None
        inlined = {k: v for k, v in target.items() if k not in UNIT_KEYS}
        # YAML reads `strain_unit: 1` as a number; the API's units are strings
        inlined["csv"] = {"text": text, **{k: str(target[k]) for k in UNIT_KEYS}}
        targets.append(inlined)
    return {**data, "calibrate": {**block, "target": targets}}

"""A study's combined dataset: its cases stacked along the swept parameters.

Curves are interpolated onto one common axis (axial strain or time), so that
``ds.sel(beta_r=0.2)`` gives every curve at that value. Built once per change
of the study's results and cached on disk.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from simulations import CaseKind, get_kind

from . import files, provenance, results
from .models import Case, Study

GRID_POINTS = 401


class DatasetUnavailable(LookupError):
    """The study has no finished case to combine yet."""


def dataset_key(cases: list[Case], trials=()) -> str:
    """Names what the dataset is built from: the finished cases' files and a calibration's scored trials."""
    digest = hashlib.sha256()
    for case in cases:
        digest.update(f"{case.id}:{case.checksum}:{case.result_path};".encode())
    for trial in trials:
        digest.update(f"t{trial.number}:{trial.state}:{trial.misfit};".encode())
    return digest.hexdigest()[:20]


def study_dataset(*, session: Session, study: Study) -> str:
    """Relative path of the study's combined netCDF file, building it if the cached one is stale."""
    done = [c for c in study.cases if c.state == "done" and c.result_path]
    if not done:
        raise DatasetUnavailable(f"study {study.id} has no finished case yet")
    key = dataset_key(done, study.trials if study.calibration_state is not None else ())
    relative = files.study_dataset_path(study.id, key)
    if study.dataset_key == key and files.resolve(relative).exists():
        return relative
    ds = combine(study=study, cases=done)
    results.write_dataset(relative, ds)
    study.dataset_key = key
    return relative


def _common_axis(kind_name: str, datasets: list) -> np.ndarray:
    coord = get_kind(kind_name).coordinate
    top = max(float(ds[coord].max()) for ds in datasets)
    return np.linspace(0.0, top, GRID_POINTS)


# what the study dataset keeps of each case as text, beside its curves and summary: long names
TEXT_VARIABLES = {
    "case_hash": "grainlab case hash: the identity of the case's physics",
    "yade_version": "YADE version the case ran on",
    "case_params": "every parameter of the case (JSON)",
}


def combine(*, study: Study, cases: list[Case]):
    """Stack finished cases along the study's swept parameters (NaN where a point has no result).

    Beside its curves and summary, every case keeps along the same dimensions its ``case_id``,
    ``case_hash``, the ``yade_version`` it ran on and ``case_params`` (all its parameters, JSON); the
    global attributes say how the file was made, and give the parameters all cases share as
    ``param_*`` (docs/datasets.md).
    """
    import xarray as xr

    kind = get_kind(study.kind)
    coord, dim = kind.coordinate, kind.dimension
    loaded = [results.open_dataset(c.result_path) for c in cases]
    axis = _common_axis(study.kind, loaded)
    swept = [name for name in study.swept if all(name in c.point for c in cases)]
    pieces = []
    for case, ds in zip(cases, loaded):
        x = ds[coord].values
        order = np.argsort(x, kind="stable")
        data: dict[str, Any] = {}
        for name, var in ds.data_vars.items():
            if var.dims != (dim,):
                continue
            y = np.interp(axis, x[order], var.values[order], left=np.nan, right=np.nan)
            data[name] = ((coord,), y, dict(var.attrs))
        for name in kind.summary:
            value = case.summary.get(name)
            data[name] = ((), float(value) if isinstance(value, (int, float)) else np.nan,
                          {"units": kind.summary[name].units, "long_name": kind.summary[name].long_name})
        data["case_id"] = ((), case.id, {"units": "1", "long_name": "grainlab case id"})
        texts = {"case_hash": case.hash, "yade_version": str(ds.attrs.get("yade_version", provenance.UNKNOWN)),
                 "case_params": json.dumps(case.params, sort_keys=True)}
        data.update({name: ((), text, {"long_name": TEXT_VARIABLES[name]}) for name, text in texts.items()})
        piece = xr.Dataset(data, coords={coord: (coord, axis, dict(ds[coord].attrs))})
        piece = piece.expand_dims({"case": [case.id]})
        for name in swept:
            piece = piece.assign_coords({name: ("case", [case.point[name]])})
        pieces.append(piece)
    combined = xr.concat(pieces, dim="case")
    unique = len({tuple(str(c.point[n]) for n in swept) for c in cases}) == len(cases)
    if len(swept) == 1 and unique:
        combined = combined.swap_dims(case=swept[0]).drop_vars("case").sortby(swept[0])
    elif swept and unique:
        # a grid point without a finished case: NaN, an empty string for the text variables
        combined = combined.set_index(case=swept).unstack("case", fill_value={n: "" for n in TEXT_VARIABLES})
        combined = combined.transpose(*swept, ...)  # unstack puts them last; the swept dimensions go first
    else:  # repeated points: the cases stay along "case", the swept values as its coordinates
        combined["case"].attrs.update({"units": "1", "long_name": "grainlab case id"})
    for name in swept:
        if name in kind.params_model.model_fields:
            combined[name].attrs.update(_parameter_labels(kind, name, combined[name].dtype.kind in "OUS"))
    combined.attrs.update(_study_attrs(study=study, kind=kind, cases=cases, loaded=loaded, swept=swept))
    if study.calibration_state is not None:
        combined = _with_calibration(combined, study, kind)
    return combined


def _with_calibration(combined, study: Study, kind: CaseKind):
    """A calibration's dataset: along ``trial`` its free parameters (coordinates) and misfit, and the
    target curves along (``target``, ``target_point``), padded with NaN (docs/datasets.md)."""
    import xarray as xr

    from simulations.calibration import AXIS, CURVES, PRESSURE, Calibrate

    block = Calibrate.model_validate(study.spec["calibrate"])
    trials = {t.number: t for t in study.trials}
    numbers = [int(n) for n in combined["trial"].values]
    combined["trial"].attrs.update({"units": "1", "long_name": "calibration trial, in the order proposed"})
    for name in block.free:
        values = [trials[n].params.get(name, np.nan) if n in trials else np.nan for n in numbers]
        combined = combined.assign_coords({name: ("trial", np.asarray(values, dtype=float))})
        combined[name].attrs.update(_parameter_labels(kind, name, False))
    combined["misfit"] = ("trial", np.asarray([_number(trials[n].misfit) if n in trials else np.nan
                                               for n in numbers], dtype=float),
                          {"units": "1", "long_name": "trial misfit: weighted normalised RMS difference from the "
                                                      "targets (simulations/CALIBRATION.md)"})
    length = max((len(t.curves[AXIS]) for t in block.target if t.curves), default=0)
    targets: dict[str, Any] = {}
    for name in (AXIS, *CURVES):
        rows = np.full((len(block.target), length), np.nan)
        for i, target in enumerate(block.target):
            values = (target.curves or {}).get(name)
            if values:
                rows[i, :len(values)] = values
        if not np.isnan(rows).all():
            var = kind.outputs[name]
            targets[f"target_{name}"] = (("target", "target_point"), rows,
                                         {"units": var.units, "long_name": f"target's {var.long_name}"})
    targets[f"target_{PRESSURE}"] = ("target", [t.confining_pressure_kpa for t in block.target],
                                     {"units": "kPa", "long_name": "target's confining pressure"})
    combined = combined.merge(xr.Dataset(targets))
    scored = [t for t in study.trials if t.state == "done" and t.misfit is not None]
    best = min(scored, key=lambda t: (t.misfit, t.number), default=None)
    combined.attrs.update({"calibration_method": block.method, "calibration_state": study.calibration_state,
                           "calibration_trials": block.trials, "calibration_free": ", ".join(block.free)})
    if best is not None:
        combined.attrs.update({"best_trial": best.number, "best_misfit": best.misfit,
                               **{f"best_{k}": v for k, v in best.params.items()}})
    return combined


def _number(value) -> float:
    return float(value) if isinstance(value, (int, float)) else np.nan


def _parameter_labels(kind: CaseKind, name: str, text: bool) -> dict[str, str]:
    """CF labels of a swept parameter's coordinate: its unit (none for a choice of words) and the
    first sentence of its description."""
    field = kind.params_model.model_fields.get(name)
    extra = field.json_schema_extra if field and isinstance(field.json_schema_extra, dict) else {}
    description = (field.description or "") if field else ""
    labels = {"long_name": description.split(". ")[0].rstrip(".") or name}
    if not text:
        labels["units"] = extra.get("unit", "1")
    return labels


def _study_attrs(*, study: Study, kind: CaseKind, cases: list[Case], loaded: list, swept: list[str]) -> dict[str, Any]:
    """The study dataset's global attributes: provenance, and the parameters every case shares."""
    def shared(values: list) -> Any:
        """The one value the cases report, else every value they report, "; "-separated."""
        known = [v for v in values if v is not None]
        found = sorted({str(v) for v in known})
        return known[0] if len(found) == 1 else "; ".join(found) or provenance.UNKNOWN

    physics = [ds.attrs.get("physics_version") for ds in loaded]
    attrs = provenance.common(
        kind=kind, title=f"{kind.title}: grainlab study {study.id} ({study.name})",
        yade_version=shared([ds.attrs.get("yade_version") for ds in loaded]),
        physics_version=shared([int(v) if v is not None else None for v in physics]),
        history_line=provenance.history(
            f"study {study.id}: {len(cases)} finished case files stacked along "
            f"{', '.join(swept) or 'case'}, curves interpolated onto {GRID_POINTS} values of {kind.coordinate}"))
    attrs.update({"study_id": study.id, "study_name": study.name, "swept_parameters": ", ".join(swept),
                  "n_cases": len(cases)})
    for name in kind.params_model.model_fields:
        values = [c.params.get(name) for c in cases]
        if name not in swept and all(v == values[0] for v in values):
            attrs[f"param_{name}"] = results.attr_value(values[0])
    if "param_seed" in attrs:
        attrs["seed"] = int(attrs["param_seed"])
    return attrs

"""A study's combined dataset: its cases stacked along the swept parameters.

Curves are interpolated onto one common axis (axial strain or time), so that
``ds.sel(beta_r=0.2)`` gives every curve at that value. Built once per change
of the study's results and cached on disk.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from simulations import get_kind

from . import files, results
from .models import Case, Study

GRID_POINTS = 401


class DatasetUnavailable(LookupError):
    """The study has no finished case to combine yet."""


def dataset_key(cases: list[Case]) -> str:
    digest = hashlib.sha256()
    for case in cases:
        digest.update(f"{case.id}:{case.checksum}:{case.result_path};".encode())
    return digest.hexdigest()[:20]


def study_dataset(*, session: Session, study: Study) -> str:
    """Relative path of the study's combined netCDF file, building it if the cached one is stale."""
    done = [c for c in study.cases if c.state == "done" and c.result_path]
    if not done:
        raise DatasetUnavailable(f"study {study.id} has no finished case yet")
    key = dataset_key(done)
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


def combine(*, study: Study, cases: list[Case]):
    """Stack finished cases along the study's swept parameters (NaN where a point has no result)."""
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
        data["case_id"] = ((), case.id, {"long_name": "grainlab case id"})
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
        combined = combined.set_index(case=swept).unstack("case")
    # otherwise (repeated points) the cases stay along "case", the swept values as its coordinates
    combined.attrs.update({"kind": study.kind, "study_id": study.id, "study_name": study.name,
                           "swept_parameters": ", ".join(swept), "n_cases": len(cases),
                           "Conventions": "CF-1.8"})
    for name in swept:
        field = kind.params_model.model_fields.get(name)
        extra = (field.json_schema_extra or {}) if field else {}
        combined[name].attrs.update({"units": extra.get("unit", "1"), "long_name": name})
    return combined

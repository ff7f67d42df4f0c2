"""Case results as xarray Datasets in netCDF4 files, with CF attributes and provenance."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from core import __version__
from simulations import get_kind

from . import files


def build_case_dataset(*, kind_name: str, arrays: dict[str, np.ndarray], attrs: dict[str, Any],
                       params: dict[str, Any], case_hash: str, provenance: dict[str, Any]):
    """Label the child's raw arrays: dimension, coordinate, units, long names, provenance."""
    import xarray as xr

    kind = get_kind(kind_name)
    coord = kind.coordinate
    data_vars = {}
    for name, var in kind.outputs.items():
        if name == coord:
            continue
        if name not in arrays:
            raise ValueError(f"the simulation did not record {name!r}")
        data_vars[name] = (kind.dimension, np.asarray(arrays[name], dtype="float64"),
                           {"units": var.units, "long_name": var.long_name})
    for name, values in arrays.items():  # extra raw arrays the script chose to record
        if name not in kind.outputs and np.ndim(values) == 1 and len(values) == len(arrays[coord]):
            data_vars[name] = (kind.dimension, np.asarray(values, dtype="float64"), {"long_name": name})
    cvar = kind.outputs[coord]
    ds = xr.Dataset(data_vars, coords={coord: (kind.dimension, np.asarray(arrays[coord], dtype="float64"),
                                                {"units": cvar.units, "long_name": cvar.long_name})})
    ds.attrs.update(_netcdf_attrs(attrs))
    ds.attrs.update({f"param_{k}": _attr_value(v) for k, v in params.items()})
    ds.attrs.update({
        "kind": kind_name,
        "case_hash": case_hash,
        "case_params": json.dumps(params, sort_keys=True),
        "grainlab_version": __version__,
        "script_hash": kind.script_version(),
        "seed": int(params.get("seed", 0)),
        "Conventions": "CF-1.8",
        **_netcdf_attrs(provenance),
    })
    return ds


def _attr_value(value: Any):
    if isinstance(value, bool):
        return int(value)
    if value is None:
        return ""
    if isinstance(value, (list, tuple)):
        return np.asarray(value)
    return value


def _netcdf_attrs(attrs: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for key, value in attrs.items():
        if isinstance(value, dict):
            out[key] = json.dumps(value, sort_keys=True)
        elif isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
            out[key] = "; ".join(value)
        elif isinstance(value, (list, tuple)) and not value:
            out[key] = ""
        else:
            out[key] = _attr_value(value)
    return out


def write_dataset(relative: str, ds) -> str:
    """Write ``ds`` as netCDF4 atomically; returns its sha256."""
    encoding = {name: {"zlib": True, "complevel": 3} for name in ds.data_vars}
    return files.atomic_write(relative, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", encoding=encoding))


def open_dataset(relative: str):
    """Open a stored result fully into memory (the file is closed on return)."""
    import xarray as xr

    with xr.open_dataset(files.resolve(relative), engine="netcdf4") as ds:
        return ds.load()


def read_child_outputs(out_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The raw arrays and JSON the YADE child left in ``out_dir``."""
    with np.load(out_dir / "result.npz") as npz:
        arrays = {name: npz[name] for name in npz.files}
    meta = json.loads((out_dir / "result.json").read_text())
    return arrays, meta


def curves(relative: str, names: list[str] | None = None, max_points: int = 500) -> dict[str, Any]:
    """A result's 1-D variables as plain lists (thinned to ``max_points``), with units, for plotting."""
    ds = open_dataset(relative)
    out: dict[str, Any] = {"variables": {}, "attrs": {}}
    dims = [d for d in ds.dims]
    n = ds.sizes[dims[0]] if dims else 0
    stride = max(1, -(-n // max_points))
    wanted = list(ds.variables) if not names else [name for name in names if name in ds.variables]
    for name in wanted:
        var = ds[name]
        if var.ndim != 1:
            continue
        values = var.values[::stride]
        out["variables"][name] = {"units": var.attrs.get("units", ""), "long_name": var.attrs.get("long_name", name),
                                  "values": [None if v != v else float(v) for v in values]}
    for key, value in ds.attrs.items():
        out["attrs"][key] = value.tolist() if hasattr(value, "tolist") else value
    return out

"""Case results as xarray Datasets in netCDF4 files, with CF attributes and provenance."""

from __future__ import annotations

import json
import math
import threading
from collections import OrderedDict
from typing import Any

import numpy as np

from simulations import get_kind

from . import files
from . import provenance as provenance_attrs


def build_case_dataset(*, kind_name: str, arrays: dict[str, np.ndarray], attrs: dict[str, Any],
                       params: dict[str, Any], case_hash: str, provenance: dict[str, Any]):
    """Label the child's raw arrays: dimension, coordinate, units, long names, provenance.

    ``attrs``: the child's scalars (the summary) and warnings; ``provenance``: what the worker knows of
    the run, ``yade_version`` above all (the child's report; ``unknown`` when absent), overriding the
    kind's ``physics_version`` when it says which one ran. The global attributes: docs/datasets.md.
    """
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
            extra = kind.extras.get(name)
            # an array the kind does not declare has no unit to give (tests/simulations/test_declared_units.py
            # keeps every array the scripts record declared)
            labels = {"units": extra.units, "long_name": extra.long_name} if extra else {"long_name": name}
            data_vars[name] = (kind.dimension, np.asarray(values, dtype="float64"), labels)
    cvar = kind.outputs[coord]
    ds = xr.Dataset(data_vars, coords={coord: (kind.dimension, np.asarray(arrays[coord], dtype="float64"),
                                                {"units": cvar.units, "long_name": cvar.long_name})})
    known = {"yade_version": provenance.get("yade_version") or provenance_attrs.UNKNOWN,
             "physics_version": provenance.get("physics_version", kind.physics_version)}
    ds.attrs.update(_netcdf_attrs(attrs))
    ds.attrs.update({f"param_{k}": attr_value(v) for k, v in params.items()})
    ds.attrs.update({
        **provenance_attrs.common(
            kind=kind, title=f"{kind.title}: grainlab case {case_hash}", **known,
            history_line=provenance_attrs.history(f"case {case_hash} labelled from YADE's raw outputs")),
        "case_hash": case_hash,
        "case_params": json.dumps(params, sort_keys=True),
        "seed": int(params.get("seed", 0)),
        **_netcdf_attrs({k: v for k, v in provenance.items() if k not in known}),
    })
    return ds


def attr_value(value: Any):
    """A value as a netCDF attribute takes it: a flag as 0/1, nothing as "", a list as an array."""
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
            out[key] = attr_value(value)
    return out


def write_dataset(relative: str, ds) -> str:
    """Write ``ds`` as netCDF4 atomically; returns its sha256."""
    encoding: dict[str, dict[str, Any]] = {name: {"zlib": True, "complevel": 3} for name in ds.data_vars}
    for name, var in ds.variables.items():
        if var.dtype.kind in "OU":  # strings as CF character arrays: CF checkers refuse netCDF4's vlen strings
            encoding.setdefault(name, {})["dtype"] = "S1"
    return files.atomic_write(relative, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", encoding=encoding))


def open_dataset(relative: str):
    """Open a stored result fully into memory (the file is closed on return)."""
    import xarray as xr

    with xr.open_dataset(files.resolve(relative), engine="netcdf4") as ds:
        return ds.load()


_CURVES: OrderedDict[tuple, dict[str, Any]] = OrderedDict()
_CURVES_MAX = 4096
_CURVES_LOCK = threading.Lock()


def curves(relative: str, names: list[str] | None = None, max_points: int = 500,
           checksum: str | None = None) -> dict[str, Any]:
    """A result's 1-D variables as plain lists (thinned to ``max_points``), with units, for plotting.

    Read with netCDF4 directly (no xarray import on the request path) and cached by path and
    checksum: result files never change once written.
    """
    key = (relative, checksum, tuple(names or ()), max_points)
    with _CURVES_LOCK:
        hit = _CURVES.get(key)
        if hit is not None:
            _CURVES.move_to_end(key)
            return hit
    value = _read_curves(relative, names, max_points)
    with _CURVES_LOCK:
        _CURVES[key] = value
        while len(_CURVES) > _CURVES_MAX:
            _CURVES.popitem(last=False)
    return value


def _read_curves(relative: str, names: list[str] | None, max_points: int) -> dict[str, Any]:
    import netCDF4

    out: dict[str, Any] = {"variables": {}, "attrs": {}}
    with netCDF4.Dataset(files.resolve(relative), "r") as ds:
        ds.set_auto_mask(False)
        dims = list(ds.dimensions)
        n = len(ds.dimensions[dims[0]]) if dims else 0
        stride = max(1, -(-n // max_points))
        for name in names or list(ds.variables):
            var = ds.variables.get(name)
            if var is None or var.ndim != 1:
                continue
            attrs = set(var.ncattrs())
            out["variables"][name] = {
                "units": var.getncattr("units") if "units" in attrs else "",
                "long_name": var.getncattr("long_name") if "long_name" in attrs else name,
                "values": [float(v) if math.isfinite(v) else None for v in var[::stride].tolist()]}
        for key in ds.ncattrs():
            value = ds.getncattr(key)
            out["attrs"][key] = value.tolist() if hasattr(value, "tolist") else value
    return out

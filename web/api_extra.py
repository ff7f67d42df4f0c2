"""Read-only endpoints the dashboard needs beyond the core API.

- ``GET /api/study-files``: the ready study files in ``studies/`` (name, kind, description);
- ``GET /api/study-files/{file}``: one of them parsed to a StudySpec dict. The file name is
  only ever looked up in the list of files that exist; no path is built from user input;
- ``GET /api/study-spec-schema``: the StudySpec JSON schema (replicates, priority bounds, ...);
- ``GET /api/specimens/{id}``: a prepared specimen's state and preparation record;
- ``GET /api/dashboard/studies/{id}/curves``: the same answer as ``/api/studies/{id}/curves``, read
  with netCDF4 directly and cached by (result path, checksum): result files are immutable, so a
  study of 100 cases is drawn in well under a second, and instantly the second time.
"""

from __future__ import annotations

import json
import math
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

import yaml
from fastapi import APIRouter, Depends, HTTPException
from sqlalchemy import select
from sqlalchemy.orm import Session

from core.config import ROOT
from simulations.study import StudySpec
from storage.db import session_scope
from storage import files, results
from storage.models import Case, Specimen, Study

STUDIES_DIR = ROOT / "studies"
SUFFIXES = (".yaml", ".yml", ".json")


def _session():
    with session_scope() as session:
        yield session


def _read_guard():
    # Same read rule as the core API (a read token when one is configured).
    from api.deps import require_read

    return require_read


router = APIRouter(prefix="/api", tags=["dashboard"], dependencies=[Depends(_read_guard())])


def _whitelist() -> dict[str, Path]:
    """File name -> path of every ready study file (the only names a request may pick)."""
    if not STUDIES_DIR.is_dir():
        return {}
    return {p.name: p for p in sorted(STUDIES_DIR.iterdir())
            if p.is_file() and p.suffix.lower() in SUFFIXES and not p.name.startswith(".")}


def _load(path: Path) -> dict[str, Any]:
    text = path.read_text(encoding="utf-8")
    data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    if not isinstance(data, dict):
        raise ValueError("not a study spec")
    return data


def _count(data: dict[str, Any]) -> int | None:
    try:
        from simulations.study import count_cases

        return count_cases(StudySpec.model_validate(data))
    except Exception:  # a file that does not validate is still listed, without a count
        return None


@router.get("/study-files")
def study_files() -> list[dict[str, Any]]:
    """The ready study files in studies/ (paper scale and demo scale)."""
    out = []
    for name, path in _whitelist().items():
        try:
            data = _load(path)
        except (ValueError, yaml.YAMLError, OSError):
            continue
        out.append({"file": name, "name": data.get("name", name), "kind": data.get("kind"),
                    "description": data.get("description", ""), "n_cases": _count(data)})
    return out


@router.get("/study-files/{file}", responses={404: {"description": "no such study file"}})
def study_file(file: str) -> dict[str, Any]:
    """One ready study file, parsed (JSON), to load into the new-study form."""
    path = _whitelist().get(file)  # only names that exist in studies/; never a path from the request
    if path is None:
        raise HTTPException(404, f"no study file {file!r}; known: {', '.join(_whitelist()) or 'none'}")
    try:
        return _load(path)
    except (ValueError, yaml.YAMLError) as exc:
        raise HTTPException(422, f"{file} is not a readable study spec: {exc}") from None


@router.get("/study-spec-schema")
def study_spec_schema() -> dict[str, Any]:
    """The StudySpec JSON schema (the form reads replicates' and priority's bounds from it)."""
    return StudySpec.model_json_schema()


@router.get("/specimens/{specimen_id}", responses={404: {"description": "no such specimen"}})
def specimen(specimen_id: str, session: Session = Depends(_session)) -> dict[str, Any]:
    """A prepared specimen (or layer): its state, preparation parameters and record."""
    if not specimen_id.isalnum() or len(specimen_id) > 64:
        raise HTTPException(404, "no such specimen")
    row = session.get(Specimen, specimen_id)
    if row is None:
        raise HTTPException(404, f"no specimen {specimen_id}")
    return {"id": row.id, "kind": row.kind, "state": row.state, "params": row.params, "info": row.info,
            "reason": row.reason, "worker": row.worker, "checksum": row.checksum,
            "created_at": row.created_at.isoformat() if row.created_at else None}


# ---------- comparison curves, cached ----------
_CACHE: OrderedDict[tuple, dict[str, Any]] = OrderedDict()
_CACHE_MAX = 4096
_LOCK = threading.Lock()


def _read_curves(relative: str, names: tuple[str, ...], max_points: int) -> dict[str, Any]:
    """A result's 1-D variables thinned to ``max_points`` (what storage.results.curves gives), via netCDF4."""
    import netCDF4

    with netCDF4.Dataset(files.resolve(relative), "r") as ds:
        ds.set_auto_mask(False)
        dims = list(ds.dimensions)
        n = len(ds.dimensions[dims[0]]) if dims else 0
        stride = max(1, -(-n // max_points))
        wanted = list(names) if names else list(ds.variables)
        out: dict[str, Any] = {}
        for name in wanted:
            var = ds.variables.get(name)
            if var is None or var.ndim != 1:
                continue
            values = var[::stride].tolist()
            attrs = set(var.ncattrs())
            out[name] = {"units": var.getncattr("units") if "units" in attrs else "",
                         "long_name": var.getncattr("long_name") if "long_name" in attrs else name,
                         "values": [None if (isinstance(v, float) and not math.isfinite(v)) else float(v) for v in values]}
        return out


def _cached_curves(relative: str, checksum: str | None, names: tuple[str, ...], max_points: int) -> dict[str, Any]:
    key = (relative, checksum, names, max_points)
    with _LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    try:
        value = _read_curves(relative, names, max_points)
    except (OSError, KeyError, IndexError, ValueError):  # fall back on storage's own reader
        value = results.curves(relative, list(names) or None, max_points)["variables"]
    with _LOCK:
        _CACHE[key] = value
        while len(_CACHE) > _CACHE_MAX:
            _CACHE.popitem(last=False)
    return value


@router.get("/dashboard/studies/{study_id}/curves", responses={404: {"description": "no such study"}})
def dashboard_study_curves(study_id: int, names: str = "", max_points: int = 400,
                           session: Session = Depends(_session)) -> dict[str, Any]:
    """Every finished case's curves keyed by case id, with its point (as /api/studies/{id}/curves), cached."""
    if session.get(Study, study_id) is None:
        raise HTTPException(404, f"no study {study_id}")
    wanted = tuple(n for n in names.split(",") if n)
    points = max(10, min(max_points, 2000))
    rows = session.execute(select(Case.id, Case.point, Case.result_path, Case.checksum)
                           .where(Case.study_id == study_id, Case.state == "done", Case.result_path.is_not(None))
                           .order_by(Case.id)).all()
    return {"cases": {str(cid): {"point": point, "variables": _cached_curves(path, checksum, wanted, points)}
                      for cid, point, path, checksum in rows}}

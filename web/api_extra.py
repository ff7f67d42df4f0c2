"""Read-only endpoints the dashboard needs beyond the core API.

- ``GET /api/study-files``: the ready study files in ``studies/`` (name, kind, description);
- ``GET /api/study-files/{file}``: one of them parsed to a StudySpec dict. The file name is
  only ever looked up in the list of files that exist; no path is built from user input;
- ``GET /api/study-spec-schema``: the StudySpec JSON schema (replicates, priority bounds, ...).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from fastapi import APIRouter, Depends, HTTPException

from core.config import ROOT
from simulations.calibration import inline_targets
from simulations.study import StudySpec, load_yaml

STUDIES_DIR = ROOT / "studies"  # the checkout's; an installed grainlab ships them as package data there
SUFFIXES = (".yaml", ".yml", ".json")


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
    """The study file as the API takes it: a calibration's csv files (named beside it) read in."""
    text = path.read_text(encoding="utf-8")
    data = json.loads(text) if path.suffix.lower() == ".json" else load_yaml(text)
    if not isinstance(data, dict):
        raise ValueError("not a study spec")
    return inline_targets(data, path.parent)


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

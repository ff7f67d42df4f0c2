"""Service health and the parameter definitions of every case kind."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from simulations import KINDS

from ..health import check_health
from ..schemas import Health

router = APIRouter(prefix="/api", tags=["meta"])


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health():
    """200 when the database, the broker and at least one worker answer; 503 says which is down.

    A worker counts while its beacon lasts, 3 beats of GRAINLAB_HEARTBEAT_S (5 s): one that stops leaves at
    once, one that is killed within 15 s. A case it was running stays `running` until another worker's
    sweep (every 2 beats) finds its attempt silent for GRAINLAB_STALE_AFTER_S (30 s): within 40 s.
    """
    report = check_health()
    return JSONResponse(report.model_dump(), status_code=200 if report.ok else 503)


@router.get("/kinds")
def kinds() -> dict[str, Any]:
    """Each case kind's parameter schema (names, units, bounds, paper defaults) and result variables."""
    return {name: {"title": kind.title, "params": kind.params_model.model_json_schema(),
                   "outputs": {k: vars(v) for k, v in kind.outputs.items()},
                   "summary": {k: vars(v) for k, v in kind.summary.items()},
                   "extras": {k: vars(v) for k, v in kind.extras.items()},
                   "coordinate": kind.coordinate, "dimension": kind.dimension,
                   "specimen_fields": list(kind.specimen_fields), "plots": list(kind.plots)}
            for name, kind in KINDS.items()}

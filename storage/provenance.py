"""The CF and provenance global attributes of every file grainlab writes, case file and study dataset.

What each attribute means: docs/datasets.md. The values that differ between the two kinds of file
(``title``, what ``history`` says was done) are built by ``storage.results`` and
``storage.datasets``; what they share is here.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from core.version import grainlab_version
from simulations import CaseKind

CONVENTIONS = "CF-1.8"
# the seed paper, as HAL cites it
REFERENCES = ("Lingran Zhang, Stéphane Lambert, François Nicot, Franck Bourrier. Contact law in granular "
              "assemblies: from statics to dynamics. NUMGE, Jun 2014, Delft, Netherlands. pp.1-6. "
              "hal-02600659, https://hal.inrae.fr/hal-02600659v1")
UNKNOWN = "unknown"


def expected_yade_version() -> str:
    """The YADE version a new case is hashed with: the fleet's (core.fleet.fleet_yade_version), or
    ``unknown`` before any worker has reported one or while Redis does not answer (the worker that runs
    the case files it under its own version then)."""
    import redis

    from core.fleet import fleet_yade_version

    try:
        return fleet_yade_version() or UNKNOWN
    except redis.RedisError:
        return UNKNOWN


def history(what: str) -> str:
    """One CF ``history`` line: when (UTC), by which grainlab, and what was done."""
    return f"{datetime.now(UTC):%Y-%m-%dT%H:%M:%SZ} grainlab {grainlab_version()}: {what}"


def source(kind: CaseKind, yade_version: str, physics_version: Any) -> str:
    """CF ``source``: the model and its version that produced the data."""
    return (f"YADE {yade_version} discrete element simulation, grainlab case kind {kind.name!r} "
            f"physics version {physics_version}")


def common(*, kind: CaseKind, title: str, yade_version: str, physics_version: Any,
           history_line: str) -> dict[str, Any]:
    """The attributes both kinds of file carry, apart from the parameters, ``seed`` and ``case_hash``."""
    return {
        "Conventions": CONVENTIONS,
        "title": title,
        "source": source(kind, yade_version, physics_version),
        "history": history_line,
        "references": REFERENCES,
        "kind": kind.name,
        "grainlab_version": grainlab_version(),
        "physics_version": physics_version,
        "yade_version": yade_version,
    }

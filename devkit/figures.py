"""The figures of a YADE child's record: every number it reported, by its path, leaving out what
measures the machine or echoes the input. The golden records (tests/goldens/) and the
before/after comparison of two checkouts (bench/compare_checkouts.py) compare these."""

from __future__ import annotations

from typing import Any

# what a child reports that measures the machine, not the physics
_SPEED = ("wall", "particle_steps_per_s")
# what echoes the input or names the code rather than a result of the run
_NOT_FIGURES = {"prep_key", "prep_params", "script_sha256", "yade_version", "threads", "warnings",
                "checkpoints", "resumed_from"}  # where a run saved and resumed: not figures


def scalars(meta: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Every number and boolean of a child's result.json or specimen.json, by its path
    (``attrs.peak_deviatoric_stress``, ``layer.deposition_stages.1.iterations``)."""
    out: dict[str, Any] = {}
    items = meta.items() if isinstance(meta, dict) else enumerate(meta)
    for key, value in items:
        key = str(key)
        if key in _NOT_FIGURES or any(word in key for word in _SPEED):
            continue
        path = f"{prefix}{key}"
        if isinstance(value, (dict, list)):
            out.update(scalars(value, path + "."))
        elif isinstance(value, (bool, int, float)):
            out[path] = value
    return out

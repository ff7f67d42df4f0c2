"""The physics: case kinds, their parameters and defaults, and the YADE scripts they run."""

from .base import CaseKind, MaterialParams, Variable
from .impact import IMPACT, ImpactParams
from .triaxial import TRIAXIAL, TriaxialParams

KINDS: dict[str, CaseKind] = {TRIAXIAL.name: TRIAXIAL, IMPACT.name: IMPACT}


def get_kind(name: str) -> CaseKind:
    """The case kind called ``name``; KeyError names the known kinds."""
    try:
        return KINDS[name]
    except KeyError:
        raise KeyError(f"unknown kind {name!r}; known: {sorted(KINDS)}") from None


__all__ = ["IMPACT", "ImpactParams", "KINDS", "CaseKind", "MaterialParams", "TRIAXIAL", "TriaxialParams",
           "Variable", "get_kind"]

"""Every array and number a YADE script reports has its units declared in its case kind."""

from __future__ import annotations

import ast

import pytest

from simulations import KINDS

TEXT_ATTRS = {"layer_deposition_method", "scale_note"}  # strings: they have no unit


def script_sources(kind) -> list[str]:
    """The kind's entry script and the modules it is split into beside it (impact.py, impact_*.py)."""
    folder, stem = kind.script_path.parent, kind.script_path.stem
    return [p.read_text() for p in [kind.script_path, *sorted(folder.glob(f"{stem}_*.py"))]]


def _reported(kind) -> tuple[set[str], set[str]]:
    """(array names, numeric scalar names) the kind's script writes, read from its source."""
    arrays: set[str] = set()
    scalars: set[str] = set()
    for node in (n for source in script_sources(kind) for n in ast.walk(ast.parse(source))):
        if not isinstance(node, ast.Assign):
            continue
        target, value = ast.unparse(node.targets[0]), node.value
        if target == "attrs" and isinstance(value, ast.Dict):
            scalars |= {k.value for k, v in zip(value.keys, value.values)
                        if not (isinstance(v, ast.Call) and ast.unparse(v.func) == "bool")} - TEXT_ATTRS
        elif target in ("S.rec", "OUTPUT_NAMES"):
            names = value.generators[0].iter if isinstance(value, ast.DictComp) else value
            arrays |= {e.value for e in names.elts}
    return arrays, scalars


@pytest.mark.parametrize("name", sorted(KINDS))
def test_reported_values_have_declared_units(name):
    kind = KINDS[name]
    arrays, scalars = _reported(kind)
    assert arrays and scalars
    assert not arrays - set(kind.outputs) - set(kind.extras), "arrays without units"
    assert not scalars - set(kind.summary) - set(kind.extras), "scalars without units"
    assert all(v.units and v.long_name for v in kind.extras.values())

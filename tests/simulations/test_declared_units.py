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
            if isinstance(names, (ast.List, ast.Tuple)):  # not a resume's S.rec = <records read back>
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


def _declared_units():
    """(where, units) of every unit a kind declares: its variables, scalars and parameters."""
    for kind in KINDS.values():
        for group in ("outputs", "summary", "extras"):
            for name, var in getattr(kind, group).items():
                yield f"{kind.name}.{group}.{name}", var.units
        for name, field in kind.params_model.model_fields.items():
            if isinstance(field.json_schema_extra, dict) and "unit" in field.json_schema_extra:
                yield f"{kind.name}.params.{name}", field.json_schema_extra["unit"]


def test_declared_units_are_cf_units():
    """CF's spelling, which UDUNITS-2 reads (``kg m-3``, ``degree``, ``m s-1``; ``1`` when
    dimensionless): ASCII, since UDUNITS also takes ``kg/m³`` or ``°`` but CF tools need not."""
    from cfunits import Units

    declared = dict(_declared_units())
    assert len(declared) > 80
    bad = {where: u for where, u in declared.items() if not (u.isascii() and Units(u).isvalid)}
    assert not bad
    assert Units(declared["triaxial.params.friction_angle_deg"]).equivalent(Units("radian"))
    assert not Units("kg per cubic nothing").isvalid  # what UDUNITS cannot read, it says

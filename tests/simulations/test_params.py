"""Every parameter's bounds, in and out, and the paper's defaults (Table 1)."""

from __future__ import annotations

import annotated_types as at
import pytest
from pydantic import ValidationError

from simulations import KINDS, TRIAXIAL
from simulations.base import allowed


def _bounded_fields():
    for kind in KINDS.values():
        for name, field in kind.params_model.model_fields.items():
            for meta in field.metadata:
                for attr, inside in (("ge", True), ("le", True), ("gt", False), ("lt", False)):
                    if isinstance(meta, getattr(at, attr.capitalize())):
                        yield pytest.param(kind.name, name, attr, getattr(meta, attr), inside,
                                           id=f"{kind.name}-{name}-{attr}")


def _nudge(value, attr: str, outward: bool):
    step = max(abs(value) * 1e-6, 1e-9) if isinstance(value, float) else 1
    sign = {"ge": -1, "gt": -1, "le": 1, "lt": 1}[attr]
    return value + sign * step if outward else value - sign * step


@pytest.mark.parametrize("kind_name, name, attr, bound, inclusive", list(_bounded_fields()))
def test_every_bound_accepts_inside_and_refuses_outside(kind_name, name, attr, bound, inclusive):
    model = KINDS[kind_name].params_model
    inside = bound if inclusive else _nudge(bound, attr, outward=False)
    try:
        model.model_validate({name: inside})
    except ValidationError as exc:  # a rule across fields (e.g. particles per layer) may still refuse it
        assert all(err["loc"][:1] != (name,) for err in exc.errors()), exc
    outside = _nudge(bound, attr, outward=True) if inclusive else bound
    with pytest.raises(ValidationError) as err:
        model.model_validate({name: outside})
    assert err.value.errors()[0]["loc"][0] == name
    assert str(bound) in allowed(model, name)


def test_paper_table_1_defaults():
    p = TRIAXIAL.validate({})
    assert (p.normal_modulus_mpa, p.stiffness_ratio, p.friction_angle_deg, p.beta_r) == (100, 0.3, 45, 0.2)
    assert p.confining_pressure_kpa == 99
    assert p.n_particles == 10_000 and p.sample_size_m == [2.9, 5.8, 2.9]
    assert p.target_porosity == 0.373 and p.rolling_law == "paper"


def test_box_scales_with_particle_count_keeping_aspect():
    p = TRIAXIAL.validate({"n_particles": 1250})
    assert p.sample_size_m == pytest.approx([1.45, 2.9, 1.45])


@pytest.mark.parametrize("bad", [{"unknown_param": 1}, {"rolling_law": "magic"}, {"beta_r": float("nan")},
                                 {"n_particles": 1.5}, {"sample_size_m": [1, 2]}, {"beta_r": "a lot"}])
def test_bad_values_are_refused(bad):
    with pytest.raises(ValidationError):
        TRIAXIAL.validate(bad)


def test_every_parameter_has_description_and_unit():
    for kind in KINDS.values():
        for name, field in kind.params_model.model_fields.items():
            assert field.description, name
            if field.annotation in (float, int):
                assert "unit" in (field.json_schema_extra or {}), name


def _numeric_fields():
    from simulations.base import _is_numeric

    for kind in KINDS.values():
        for name, field in kind.params_model.model_fields.items():
            if _is_numeric(field.annotation):
                yield pytest.param(kind.name, name, id=f"{kind.name}-{name}")


@pytest.mark.parametrize("kind_name, name", list(_numeric_fields()))
@pytest.mark.parametrize("value", [True, False, "0.15", "300"])
def test_numbers_are_strict_a_boolean_or_a_string_is_refused(kind_name, name, value):
    model = KINDS[kind_name].params_model
    default = model.model_fields[name].default
    given = [value] * len(default) if isinstance(default, list) else value
    with pytest.raises(ValidationError) as err:
        model.model_validate({name: given})
    first = err.value.errors()[0]
    assert first["loc"] == (name,) and first["type"] == "number_type", first


def test_integral_floats_still_count_as_integers():
    assert TRIAXIAL.validate({"n_particles": 2000.0, "seed": 3.0}).n_particles == 2000


@pytest.mark.parametrize("given", [{"n_particles": 100, "mean_radius_m": 1e-4},
                                   {"n_particles": 200_000, "mean_radius_m": 10}])
def test_a_scaled_box_outside_its_own_bounds_is_refused(given):
    """Found by the property test: the box scaled from n_particles and mean_radius_m was stored
    although it would not validate as a sample_size_m (0.0029 m, 1573 m)."""
    with pytest.raises(ValidationError, match="sample_size_m: the box scaled"):
        TRIAXIAL.validate(given)
    assert TRIAXIAL.validate({**given, "sample_size_m": [1, 2, 1]}).sample_size_m == [1, 2, 1]

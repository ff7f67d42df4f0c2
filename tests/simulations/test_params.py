"""Every parameter's bounds, in and out, and the paper's defaults (Table 1)."""

from __future__ import annotations

from pathlib import Path

import annotated_types as at
import pytest
from pydantic import ValidationError

from simulations import IMPACT, KINDS, TRIAXIAL
from simulations.base import allowed

ROOT = Path(__file__).resolve().parents[2]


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
    # nor does a given box hold such grains: 1e-4 m grains rattle in it, 10 m grains do not fit
    with pytest.raises(ValidationError, match="beyond the ±25% allowed"):
        TRIAXIAL.validate({**given, "sample_size_m": [1, 2, 1]})


def test_a_box_too_small_for_its_grains_is_refused_with_the_numbers():
    """Issue 33: 200,000 grains of 0.1 m in a 2 cm box ran with grains shrunk to a fraction of a
    millimetre, flagged only in a warning. The refusal names the fields and the volumes."""
    with pytest.raises(ValidationError) as err:
        TRIAXIAL.validate({"n_particles": 200_000, "sample_size_m": [0.02, 0.04, 0.02]})
    first = err.value.errors()[0]
    assert first["loc"] == ("sample_size_m",) and first["type"] == "box_does_not_fit"
    for text in ("holds 1.6e-05 m³", "200000 grains of mean_radius_m 0.1 m", "target_porosity 0.373",
                 "need 1420 m³", "-99.8%", "±25%"):
        assert text in first["msg"], first["msg"]


def test_a_box_too_large_for_its_grains_is_refused():
    with pytest.raises(ValidationError, match=r"mean radius of 0.19\d+ m \(\+9\d\.\d%\), beyond the ±25% allowed"):
        TRIAXIAL.validate({"n_particles": 1000, "sample_size_m": [3.0, 6.0, 3.0]})


@pytest.mark.parametrize("porosity", [0.3, 0.373, 0.5])
@pytest.mark.parametrize("spread", [0.0, 0.25, 0.6])
@pytest.mark.parametrize("n_particles", [100, 10_000, 200_000])
def test_every_box_scaled_from_the_paper_fits_its_grains(porosity, spread, n_particles):
    """The tolerance admits the paper's own box (and every box scaled from it), whose grains at
    the paper's porosity are 12 % smaller than its mean radius."""
    p = TRIAXIAL.validate({"target_porosity": porosity, "radius_spread": spread, "n_particles": n_particles})
    assert TRIAXIAL.validate(p.model_dump()).sample_size_m == p.sample_size_m


@pytest.mark.parametrize("name", ["demo-triaxial.yaml", "calibration-triaxial.yaml"])
def test_demo_scale_studies_keep_their_grain_size(name):
    """The demo-scale studies' box holds their grains at mean_radius_m and target_porosity within
    1 %, far inside the 10 % beyond which the script warns that the radius changed."""
    from simulations.study import StudySpec, expand, load_yaml
    from simulations.triaxial import filling_radius_m

    spec = StudySpec.model_validate(load_yaml((ROOT / "studies" / name).read_text()))
    for case in expand(spec):
        radius = filling_radius_m(case.sample_size_m, case.target_porosity, case.n_particles, case.radius_spread)
        assert radius == pytest.approx(case.mean_radius_m, rel=0.01)


def test_an_impact_layer_keeps_the_grain_size_and_counts_its_grains():
    """The impact kind cannot make the triaxial mistake: it takes no particle count, the layer's
    count follows from layer_size_m at mean_radius_m, and a layer too thin or too small is refused."""
    assert "n_particles" not in IMPACT.params_model.model_fields
    with pytest.raises(ValidationError, match="at least 4 particle diameters"):
        IMPACT.validate({"layer_size_m": [0.2, 0.2, 0.06], "projectile_radius_m": 0.05, "mean_radius_m": 0.01})
    with pytest.raises(ValidationError, match="more than 400000"):
        IMPACT.validate({"layer_size_m": [20, 20, 3.89], "mean_radius_m": 0.05})

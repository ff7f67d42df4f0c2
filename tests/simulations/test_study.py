"""Sweep expansion and canonical case identity."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from simulations import TRIAXIAL
from simulations.study import StudySpec, count_cases, expand


def spec(**kw) -> StudySpec:
    return StudySpec.model_validate({"name": "t", "kind": "triaxial", **kw})


def test_grid_is_the_cartesian_product_in_order():
    cases = expand(spec(sweep={"grid": {"beta_r": [0, 0.2], "confining_pressure_kpa": [99, 200, 300]}}))
    assert [(c.beta_r, c.confining_pressure_kpa) for c in cases] == [
        (0, 99), (0, 200), (0, 300), (0.2, 99), (0.2, 200), (0.2, 300)]


def test_zip_takes_values_together_and_needs_equal_lengths():
    cases = expand(spec(sweep={"zip": {"beta_r": [0, 0.2], "friction_angle_deg": [30, 45]}}))
    assert [(c.beta_r, c.friction_angle_deg) for c in cases] == [(0, 30), (0.2, 45)]
    with pytest.raises(ValidationError, match="equal lengths"):
        spec(sweep={"zip": {"beta_r": [0, 0.2], "friction_angle_deg": [30]}})


def test_cases_list_and_base_alone():
    cases = expand(spec(base={"n_particles": 500}, sweep={"cases": [{"beta_r": 0}, {"seed": 7}]}))
    assert [(c.beta_r, c.seed, c.n_particles) for c in cases] == [(0, 1, 500), (0.2, 7, 500)]
    assert len(expand(spec())) == 1


def test_replicates_give_consecutive_seeds_per_point():
    s = spec(base={"seed": 10}, replicates=3, sweep={"grid": {"beta_r": [0, 0.2]}})
    cases = expand(s)
    assert [(c.beta_r, c.seed) for c in cases] == [(0, 10), (0, 11), (0, 12), (0.2, 10), (0.2, 11), (0.2, 12)]
    assert s.swept() == ["beta_r", "seed"]


def test_errors_point_at_the_value_given():
    with pytest.raises(ValidationError) as err:
        expand(spec(base={"n_particles": 50}, sweep={"grid": {"beta_r": [0, 20]}}))
    locs = {tuple(e["loc"]) for e in err.value.errors()}
    assert locs == {("base", "n_particles"), ("sweep", "grid", "beta_r", 1)}


def test_unknown_parameter_and_kind_are_refused():
    with pytest.raises(ValidationError) as err:
        expand(spec(base={"betar": 0.1}))
    assert err.value.errors()[0]["loc"] == ("base", "betar")
    with pytest.raises(ValidationError, match="unknown kind"):
        StudySpec.model_validate({"name": "t", "kind": "shear-box"})


def test_too_many_cases_refused_before_building_them():
    s = spec(sweep={"grid": {"seed": list(range(100)), "beta_r": [0.1] * 100}})
    assert count_cases(s) == 10_000
    with pytest.raises(ValidationError, match="10000 cases"):
        expand(s, max_cases=1000)


def test_hash_ignores_spelling_and_explicit_defaults():
    a = TRIAXIAL.validate({"n_particles": 2000, "beta_r": 0})
    b = TRIAXIAL.validate({"n_particles": 2000.0, "beta_r": 0.0, "friction_angle_deg": 45, "rolling_law": "paper"})
    c = TRIAXIAL.validate({"n_particles": 2000, "beta_r": 1e-1})
    assert TRIAXIAL.case_hash(a) == TRIAXIAL.case_hash(b) != TRIAXIAL.case_hash(c)


def test_specimen_is_shared_by_cases_that_differ_only_after_preparation():
    base = {"n_particles": 2000}
    p = [TRIAXIAL.validate({**base, "beta_r": b, "confining_pressure_kpa": s})
         for b in (0, 0.2) for s in (99, 200, 300)]
    assert len({TRIAXIAL.specimen_hash(x) for x in p}) == 3
    assert len({TRIAXIAL.case_hash(x) for x in p}) == 6


def test_base_values_overridden_by_the_sweep_are_still_checked():
    with pytest.raises(ValidationError) as err:
        expand(spec(base={"beta_r": 20}, sweep={"grid": {"beta_r": [0, 0.2]}}))
    assert [e["loc"] for e in err.value.errors()] == [("base", "beta_r")]

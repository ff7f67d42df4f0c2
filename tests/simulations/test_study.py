"""Sweep expansion and canonical case identity."""

from __future__ import annotations

import functools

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
    s = spec(sweep={"grid": {"seed": list(range(100)), "beta_r": [0.01 * i for i in range(100)]}})
    assert count_cases(s) == 10_000
    with pytest.raises(ValidationError, match="10000 cases"):
        expand(s, max_cases=1000)


def test_hash_ignores_spelling_and_explicit_defaults():
    a = TRIAXIAL.validate({"n_particles": 2000, "beta_r": 0})
    b = TRIAXIAL.validate({"n_particles": 2000.0, "beta_r": 0.0, "friction_angle_deg": 45, "rolling_law": "paper"})
    c = TRIAXIAL.validate({"n_particles": 2000, "beta_r": 1e-1})
    h = functools.partial(TRIAXIAL.case_hash, yade_version="2023.02a")
    assert h(a) == h(b) != h(c)


def test_specimen_is_shared_by_cases_that_differ_only_after_preparation():
    base = {"n_particles": 2000}
    p = [TRIAXIAL.validate({**base, "beta_r": b, "confining_pressure_kpa": s})
         for b in (0, 0.2) for s in (99, 200, 300)]
    assert len({TRIAXIAL.specimen_hash(x, yade_version="2023.02a") for x in p}) == 3
    assert len({TRIAXIAL.case_hash(x, yade_version="2023.02a") for x in p}) == 6


def test_base_values_overridden_by_the_sweep_are_still_checked():
    with pytest.raises(ValidationError) as err:
        expand(spec(base={"beta_r": 20}, sweep={"grid": {"beta_r": [0, 0.2]}}))
    assert [e["loc"] for e in err.value.errors()] == [("base", "beta_r")]


@pytest.mark.parametrize("sweep, where", [({"zip": {}}, ("sweep", "zip")), ({"grid": {}}, ("sweep", "grid")),
                                          ({"cases": []}, ("sweep", "cases")),
                                          ({"zip": {"beta_r": []}}, ("sweep", "zip", "beta_r"))])
def test_an_empty_sweep_is_refused_naming_it(sweep, where):
    """Absent means the base case alone; an empty grid, zip or cases list means nothing and is refused."""
    with pytest.raises(ValidationError) as err:
        spec(sweep=sweep)
    assert err.value.errors()[0]["loc"] == where


@pytest.mark.parametrize("kw, where", [
    ({"sweep": {"grid": {"beta_r": [0.1, 0.2, 0.1]}}}, ("sweep", "grid", "beta_r", 2)),
    ({"sweep": {"grid": {"n_particles": [2000, 2000.0]}}}, ("sweep", "grid", "n_particles", 1)),
    ({"sweep": {"grid": {"sample_size_m": [[1, 2, 1], [1.0, 2.0, 1.0]]}}}, ("sweep", "grid", "sample_size_m", 1)),
])
def test_repeated_grid_values_are_refused_at_the_repeat(kw, where):
    with pytest.raises(ValidationError) as err:
        spec(**kw)
    assert err.value.errors()[0]["loc"] == where


@pytest.mark.parametrize("kw, where", [
    ({"sweep": {"zip": {"beta_r": [0.1, 0.2, 0.1], "seed": [1, 2, 1]}}}, ("sweep", "zip")),
    ({"sweep": {"cases": [{"beta_r": 0.3}, {"seed": 1}, {}]}}, ("sweep", "cases", 2)),  # both the base case
    ({"sweep": {"grid": {"seed": [1, 2]}}, "replicates": 2}, ("sweep", "grid")),  # seed 2 twice
])
def test_sweeps_that_expand_to_identical_cases_are_refused(kw, where):
    with pytest.raises(ValidationError) as err:
        expand(spec(**kw))
    assert [e["loc"] for e in err.value.errors()] == [where]
    assert "identical" in err.value.errors()[0]["msg"]


def test_yaml_files_read_exponent_numbers_as_numbers():
    from simulations.study import load_yaml

    data = load_yaml("a: 1e-3\nb: -2E+5\nc: 1.5e-3\nd: '1e-3'\ne: 1e3x\nf: 7\n")
    assert data == {"a": 1e-3, "b": -2e5, "c": 1.5e-3, "d": "1e-3", "e": "1e3x", "f": 7}
    with pytest.raises(Exception, match="could not determine a constructor"):
        load_yaml("a: !!python/name:os.system x\n")


def test_error_lists_are_capped_with_a_count():
    from simulations.study import MAX_ERRORS, field_errors

    with pytest.raises(ValidationError) as err:
        expand(spec(base={f"k{i}": 1 for i in range(MAX_ERRORS + 7)}))
    out = field_errors(err.value, "triaxial")
    assert len(out) == MAX_ERRORS + 1 and out[-1]["msg"].startswith("7 more errors")


@pytest.mark.parametrize("seed", [".exe", None, [1], True, 1.5])
def test_replicates_count_from_a_validated_seed(seed):
    """Found by the fuzz run: int(seed) + rep on the raw value was a 500 (".exe", None) or read
    true and 1.5 as 1; the point's seed is validated first."""
    with pytest.raises(ValidationError) as err:
        expand(spec(replicates=2, sweep={"cases": [{"seed": seed}]}))
    assert {e["loc"] for e in err.value.errors()} == {("sweep", "cases", 0, "seed")}


def test_replicate_seeds_past_the_largest_seed_are_refused_at_replicates():
    """Found by make fuzz: each valid point's later seeds were refused as a bad seed value."""
    with pytest.raises(ValidationError) as err:
        expand(spec(replicates=3, sweep={"zip": {"seed": [2**31 - 2, 5]}}))
    assert [(e["loc"], e["type"]) for e in err.value.errors()] == [(("replicates",), "replicate_seed")]

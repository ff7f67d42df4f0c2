"""The triaxial kind's small-strain and peak outputs (simulations/triaxial_analysis.py): on synthetic
curves with known answers, and on a real YADE run stored as the worker stores it, each recomputed
from the file's recorded curves by its definition (simulations/TRIAXIAL.md, "Small-strain outputs")."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from simulations import TRIAXIAL
from simulations.triaxial_analysis import (
    DILATANCY_HALF_WINDOW,
    NAMES,
    SECANT_STRAIN,
    SUMMARY,
    TANGENT_STRAIN,
    small_strain_outputs,
)

SIGMA3 = 99e3


def curves(e_max: float = 0.2, n: int = 400, q=None, ev=None, lateral=None, start: float = 2e-5):
    """Records as the script writes them: n + 1 points from `start` (the first, 10 steps into the shear) to e_max."""
    ea = np.concatenate([[start], np.linspace(e_max / n, e_max, n)])
    return {"axial_strain": ea,
            "deviatoric_stress": q(ea) if q else 2e7 * ea,
            "volumetric_strain": ev(ea) if ev else 0.5 * ea,
            "lateral_strain_x": lateral(ea) if lateral else -0.25 * ea,
            "lateral_strain_z": lateral(ea) if lateral else -0.25 * ea}


def test_the_kind_declares_them_as_summary_with_cf_units():
    assert set(NAMES) <= set(TRIAXIAL.summary) and not set(NAMES) & set(TRIAXIAL.extras)
    assert {k: TRIAXIAL.summary[k].units for k in NAMES} == {
        "youngs_modulus": "Pa", "initial_tangent_modulus": "Pa", "poissons_ratio": "1",
        "peak_friction_angle_deg": "degree", "dilatancy_angle_deg": "degree"}
    assert TRIAXIAL.summary["youngs_modulus"] == SUMMARY["youngs_modulus"]
    # the long names state the strains the values are taken at
    assert "0.1 %" in SUMMARY["youngs_modulus"].long_name and "0.5 %" in SUMMARY["initial_tangent_modulus"].long_name


def test_a_linear_curve_gives_its_modulus_whatever_the_deviator_at_the_start():
    # q0: the consolidated specimen's residual deviator, which the increments from the first record remove
    for q0 in (0.0, 1500.0, -800.0):
        values, warnings = small_strain_outputs(curves(q=lambda e, q0=q0: q0 + 3e7 * e), SIGMA3)
        assert values["youngs_modulus"] == pytest.approx(3e7, rel=1e-9)
        assert values["initial_tangent_modulus"] == pytest.approx(3e7, rel=1e-9)
        assert warnings == []


def test_a_curving_curve_gives_the_secant_at_the_stated_strain_and_the_tangent_at_the_start():
    e0, k, c = 2e-5, 4e7, 2e9          # q = k (e - e0) - c (e - e0)^2 from the first record
    values, _ = small_strain_outputs(curves(q=lambda e: k * (e - e0) - c * (e - e0) ** 2, start=e0), SIGMA3)
    # the secant at 0.1 %: q is interpolated between the records around it, exact at a record (0.1 % is one)
    assert values["youngs_modulus"] == pytest.approx(k - c * (SECANT_STRAIN - e0), rel=1e-9)
    assert values["initial_tangent_modulus"] == pytest.approx(k, rel=1e-9)
    assert values["initial_tangent_modulus"] > values["youngs_modulus"]


def test_the_secant_is_interpolated_between_records():
    # 0.1 % between two records (spacing 0.125 % at axial_strain_max 0.5): linear in between
    data = curves(e_max=0.5, q=lambda e: 1e7 * e + 5e9 * e ** 2)
    ea, q = data["axial_strain"], data["deviatoric_stress"]
    q_s = q[0] + (q[1] - q[0]) * (SECANT_STRAIN - ea[0]) / (ea[1] - ea[0])
    values, _ = small_strain_outputs(data, SIGMA3)
    assert values["youngs_modulus"] == pytest.approx((q_s - q[0]) / (SECANT_STRAIN - ea[0]), rel=1e-12)


def test_a_known_lateral_to_axial_ratio_gives_poissons_ratio():
    values, _ = small_strain_outputs(curves(lateral=lambda e: -0.23 * e), SIGMA3)
    assert values["poissons_ratio"] == pytest.approx(0.23, rel=1e-9)
    # the mean of the two lateral strains: an anisotropic bulge
    data = curves()
    data["lateral_strain_x"], data["lateral_strain_z"] = -0.1 * data["axial_strain"], -0.3 * data["axial_strain"]
    assert small_strain_outputs(data, SIGMA3)[0]["poissons_ratio"] == pytest.approx(0.2, rel=1e-9)
    # lateral strains that shrink (compression positive): a negative ratio, not hidden
    assert small_strain_outputs(curves(lateral=lambda e: 0.1 * e), SIGMA3)[0]["poissons_ratio"] == pytest.approx(-0.1)


def peaked(e):
    """q peaking at 5 % strain at 400 kPa; ε_v contracting, then dilating at slope −1 around the peak."""
    q = 4e5 * np.exp(-(((e - 0.05) / 0.04) ** 2))
    ev = np.where(e < 0.03, 0.2 * e, 0.006 - (e - 0.03))
    return q, ev


def test_the_peak_gives_the_friction_and_dilatancy_angles():
    data = curves(q=lambda e: peaked(e)[0], ev=lambda e: peaked(e)[1])
    values, warnings = small_strain_outputs(data, SIGMA3)
    q_p = data["deviatoric_stress"].max()
    assert values["peak_friction_angle_deg"] == pytest.approx(math.degrees(math.asin(q_p / (q_p + 2 * SIGMA3))))
    # dε_v/dε_a = −1: sin ψ = 1 / (2 + 1)
    assert values["dilatancy_angle_deg"] == pytest.approx(math.degrees(math.asin(1 / 3)), rel=1e-9)
    assert warnings == []
    # a slope of −0.4: sin ψ = 0.4 / 2.4; contraction at the peak (slope +0.3): a negative angle
    for slope, sin_psi in ((-0.4, 0.4 / 2.4), (0.3, -0.3 / 1.7)):
        data["volumetric_strain"] = 0.01 + slope * data["axial_strain"]
        psi = small_strain_outputs(data, SIGMA3)[0]["dilatancy_angle_deg"]
        assert psi == pytest.approx(math.degrees(math.asin(sin_psi)), rel=1e-9)


def test_the_dilatancy_is_fitted_within_the_window_around_the_peak_only():
    # slope −1 within the window, −3 beyond it: only the window counts
    def ev(e):
        return np.where(np.abs(e - 0.05) <= DILATANCY_HALF_WINDOW, -(e - 0.05), -3 * (e - 0.05))
    data = curves(q=lambda e: peaked(e)[0], ev=ev)
    assert small_strain_outputs(data, SIGMA3)[0]["dilatancy_angle_deg"] == pytest.approx(
        math.degrees(math.asin(1 / 3)), rel=1e-9)


def test_what_cannot_be_computed_is_left_out_with_a_warning():
    # a run that sheared less than 0.1 %: neither the secant nor Poisson's ratio
    values, warnings = small_strain_outputs(curves(e_max=8e-4, n=20), SIGMA3)
    assert values["youngs_modulus"] is None and values["poissons_ratio"] is None
    assert any(w.startswith("youngs_modulus and poissons_ratio left out") and "0.1 %" in w for w in warnings)
    assert values["initial_tangent_modulus"] == pytest.approx(2e7)  # its 21 records are up to 0.5 %
    # too few records up to 0.5 % for the fit
    sparse = curves(e_max=0.5, n=80)  # one record per 0.625 %
    values, warnings = small_strain_outputs(sparse, SIGMA3)
    assert values["initial_tangent_modulus"] is None and values["youngs_modulus"] == pytest.approx(2e7)
    assert any(w.startswith("initial_tangent_modulus left out: 1 record(s)") for w in warnings)
    # no lateral strains recorded
    data = curves()
    del data["lateral_strain_x"]
    values, warnings = small_strain_outputs(data, SIGMA3)
    assert values["poissons_ratio"] is None and values["youngs_modulus"] == pytest.approx(2e7)
    assert "poissons_ratio left out: the case recorded no lateral strains" in warnings
    # contraction faster than the axial strain: no angle has sin ψ < −1
    values, warnings = small_strain_outputs(curves(ev=lambda e: 1.5 * e), SIGMA3)
    assert values["dilatancy_angle_deg"] is None and any("1.5 times" in w for w in warnings)
    # no positive deviatoric stress: no peak to speak of
    values, warnings = small_strain_outputs(curves(q=lambda e: -1e3 - e), SIGMA3)
    assert values["peak_friction_angle_deg"] is None and values["dilatancy_angle_deg"] is None
    assert any(w.startswith("peak_friction_angle_deg and dilatancy_angle_deg left out") for w in warnings)
    # a record that is not a number: what it enters is left out, the rest is kept
    data = curves()
    data["lateral_strain_z"] = data["lateral_strain_z"].copy()
    data["lateral_strain_z"][1] = np.nan
    values, warnings = small_strain_outputs(data, SIGMA3)
    assert values["poissons_ratio"] is None and values["youngs_modulus"] == pytest.approx(2e7)
    assert "poissons_ratio left out: it is not finite (the records it is taken from are not)" in warnings
    assert all(v is None or math.isfinite(v) for v in values.values())


def test_with_derived_puts_them_in_the_scripts_attributes():
    attrs = {"peak_deviatoric_stress": 1.0, "peak_friction_angle_deg": -1.0, "dilatancy_angle_deg": 7.0,
             "warnings": ["from the script"]}
    data = curves(e_max=8e-4, n=20)  # short of 0.1 %: no secant modulus, no Poisson's ratio
    out = TRIAXIAL.with_derived({**attrs, "youngs_modulus": 5.0}, data, {"confining_pressure_kpa": 99.0})
    expected, warnings = small_strain_outputs(data, 99e3)
    # computed: in place of the script's value; left out: a value of the same name goes too
    assert out["peak_friction_angle_deg"] == expected["peak_friction_angle_deg"] > 0
    assert out["dilatancy_angle_deg"] == expected["dilatancy_angle_deg"] < 0  # ε_v rises at half ε_a's rate
    assert "youngs_modulus" not in out and "poissons_ratio" not in out
    assert out["peak_deviatoric_stress"] == 1.0
    assert out["warnings"] == ["from the script", *warnings] and len(warnings) == 1
    assert attrs["peak_friction_angle_deg"] == -1.0  # not changed in place
    # σ3 from the case's parameters; their default when they predate it
    angle = {kpa: TRIAXIAL.with_derived({}, curves(), {"confining_pressure_kpa": kpa})["peak_friction_angle_deg"]
             for kpa in (99.0, 300.0)}
    assert TRIAXIAL.with_derived({}, curves(), {})["peak_friction_angle_deg"] == angle[99.0] > angle[300.0]
    # a kind that derives nothing keeps its script's attributes as they are
    from simulations import IMPACT
    assert IMPACT.derive is None and IMPACT.with_derived(attrs, {}, {}) == attrs


# ------------------------------------------------------------------ a real run, stored by the worker

# 300 grains without rolling resistance peak at about 1.5 % and soften after: the window around the
# peak lies inside the run. About 10 s of one core.
REAL = {"n_particles": 300, "axial_strain_max": 0.05, "beta_r": 0.0}


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    from devkit.direct import run_direct

    return run_direct("triaxial", REAL, tmp_path_factory.mktemp("triaxial_analysis"))


@pytest.fixture
def database_url(tmp_path) -> str:
    """One backend: what is checked here is the curves and the summary, not the database."""
    return f"sqlite:///{tmp_path / 'grainlab.sqlite'}"


@pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")
def test_a_real_run_stored_by_the_worker_carries_them_by_their_definitions(real_run, settings_env):
    from simulations.study import StudySpec, expand
    from storage import cases as case_store
    from storage import files, results
    from storage.db import session_scope
    from storage.studies import create_study
    from tests.cf import cf_problems
    from workers.execute import _store_result

    spec = StudySpec.model_validate({"name": "small-strain", "kind": "triaxial", "base": REAL})
    with session_scope() as s:
        study = create_study(session=s, spec=spec.model_dump(mode="json"), kind_name="triaxial", swept=[],
                             cases=expand(spec), yade_version="unknown")
        case = study.cases[0]
        attempt = case_store.claim_case(session=s, case_id=case.id, worker="test")
        ids = case.id, attempt.id, attempt.number, dict(case.params), case.hash
    _store_result(ids[0], ids[1], ids[2], "triaxial", ids[3], ids[4], None, real_run["out"])
    with session_scope() as s:
        case = case_store.get_case(session=s, case_id=ids[0])
        state, summary, relative = case.state, dict(case.summary), case.result_path
    assert state == "done"
    ds = results.open_dataset(relative)

    # every one of them in the case's summary and its file, none left out
    assert not [w for w in summary["warnings"] if "left out" in w], summary["warnings"]
    for name in NAMES:
        assert summary[name] == ds.attrs[name], name
    ea = ds["axial_strain"].values
    q = ds["deviatoric_stress"].values
    ev = ds["volumetric_strain"].values
    lateral = (ds["lateral_strain_x"].values + ds["lateral_strain_z"].values) / 2
    assert ea[0] < 1e-4 and np.all(np.diff(ea) > 0)

    # recomputed from the file's curves by their definitions (simulations/TRIAXIAL.md)
    run = SECANT_STRAIN - ea[0]
    assert summary["youngs_modulus"] == pytest.approx((np.interp(SECANT_STRAIN, ea, q) - q[0]) / run, rel=1e-9)
    assert summary["poissons_ratio"] == pytest.approx(
        -(np.interp(SECANT_STRAIN, ea, lateral) - lateral[0]) / run, rel=1e-9)
    first = ea <= TANGENT_STRAIN
    assert summary["initial_tangent_modulus"] == pytest.approx(np.polyfit(ea[first] - ea[0], q[first], 2)[1],
                                                               rel=1e-6)
    ip = int(np.argmax(q))
    sigma3 = REAL.get("confining_pressure_kpa", 99.0) * 1e3
    assert summary["peak_friction_angle_deg"] == pytest.approx(
        math.degrees(math.asin(q[ip] / (q[ip] + 2 * sigma3))), rel=1e-12)
    # the script's own figure, by the same definition
    assert summary["peak_friction_angle_deg"] == pytest.approx(real_run["meta"]["attrs"]["peak_friction_angle_deg"])
    near = np.abs(ea - ea[ip]) <= DILATANCY_HALF_WINDOW
    assert DILATANCY_HALF_WINDOW < ea[ip] < ea[-1] - DILATANCY_HALF_WINDOW  # a peak inside the run
    rate = np.polyfit(ea[near], ev[near], 1)[0]
    assert summary["dilatancy_angle_deg"] == pytest.approx(math.degrees(math.asin(-rate / (2 - rate))), rel=1e-6)

    # what they measure on this loose 300-grain specimen (TRIAXIAL.md): moduli of some tens of MPa, the
    # tangent at the start above the secant, a Poisson's ratio about 0.2, dilation at the peak
    assert 5e6 < summary["youngs_modulus"] < 1e8
    assert 1.0 <= summary["initial_tangent_modulus"] / summary["youngs_modulus"] < 1.2
    assert 0.1 < summary["poissons_ratio"] < 0.3
    assert 20 < summary["peak_friction_angle_deg"] < 40 and 0 < summary["dilatancy_angle_deg"] < 30
    # and the file with them is CF-clean
    assert cf_problems(files.resolve(relative)) == []

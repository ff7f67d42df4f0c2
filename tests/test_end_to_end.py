"""The whole path with real parts: HTTP → Redis → Celery worker → YADE child → netCDF → xarray."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from simulations import IMPACT, TRIAXIAL
from tests.cf import assert_case_file, assert_provenance, cf_problems, units_problems

SMALL = {"n_particles": 300, "axial_strain_max": 0.04}
# about 430 grains under a 0.3 m projectile for 20 ms: a few seconds of YADE, the layer shared
SMALL_IMPACT = {"layer_size_m": [2.0, 2.0, 0.9], "projectile_radius_m": 0.3, "duration_s": 0.02}


def _run_two_case_study(stack, name, **extra):
    with stack.client() as c:
        r = c.post("/api/studies", json={"name": name, "kind": "triaxial", "base": SMALL,
                                         "sweep": {"grid": {"beta_r": [0.0, 0.2]}}, **extra})
        assert r.status_code == 201, r.text
        study = r.json()
    final = stack.wait_study(study["id"], timeout=420)
    return study, final


@pytest.mark.parametrize("which", ["stack", "pg_stack"])
def test_two_case_study_end_to_end(request, which, tmp_path):
    stack = request.getfixturevalue(which)
    study, final = _run_two_case_study(stack, f"e2e-{which}")
    assert final["state"] == "done", final
    assert final["progress"] == 1.0
    with stack.client() as c:
        cases = c.get(f"/api/studies/{study['id']}/cases").json()["items"]
        assert all(case["attempts"] and case["attempts"][-1]["outcome"] == "done" for case in cases)
        assert len({case["specimen"] for case in cases}) == 1  # β_r does not change the specimen
        paths = {}
        for case in cases:
            r = c.get(f"/api/cases/{case['id']}/result.nc")
            assert r.status_code == 200 and r.headers["content-type"] == "application/x-netcdf"
            path = tmp_path / f"case-{case['id']}.nc"
            path.write_bytes(r.content)
            paths[path] = case
            assert case["summary"]["peak_deviatoric_stress"] > 0
        r = c.get(f"/api/studies/{study['id']}/dataset.nc")
        assert r.status_code == 200
        (tmp_path / "study.nc").write_bytes(r.content)

    for path, case in paths.items():
        assert cf_problems(path) == []
        with xr.open_dataset(path) as ds:
            assert units_problems(ds) == []
            assert_case_file(ds, TRIAXIAL, case_hash=case["hash"], params=case["params"])
            for name in ("time", "lateral_strain_x", "lateral_strain_z"):  # recorded beside the outputs
                assert ds[name].attrs["units"] == TRIAXIAL.extras[name].units, name
            for name, var in TRIAXIAL.outputs.items():
                assert ds[name].attrs["units"] == var.units, name
                assert ds[name].attrs["long_name"], name
                values = ds[name].values
                assert values.size > 20 and np.all(np.isfinite(values)), name
                if name not in ("unbalanced_force",):
                    assert np.ptp(values) > 0, f"{name} is constant"
            assert ds["axial_strain"].max() >= 0.039
            assert float(ds["deviatoric_stress"].max()) == pytest.approx(ds.attrs["peak_deviatoric_stress"], rel=1e-6)

    assert cf_problems(tmp_path / "study.nc") == []
    with xr.open_dataset(tmp_path / "study.nc") as ds:
        assert units_problems(ds) == []
        assert_provenance(ds.attrs, TRIAXIAL)
        for case in cases:
            assert ds["case_hash"].sel(beta_r=case["params"]["beta_r"]).item() == case["hash"]
        assert ds["deviatoric_stress"].dims == ("beta_r", "axial_strain")
        with_rolling = ds["deviatoric_stress"].sel(beta_r=0.2)
        without = ds["deviatoric_stress"].sel(beta_r=0.0)
        assert np.isfinite(with_rolling).sum() > 20 and np.isfinite(without).sum() > 20
        assert float(ds["peak_deviatoric_stress"].sel(beta_r=0.2)) > 0


def test_impact_study_end_to_end(stack, tmp_path):
    """Two impacts on one small layer: their files and the study's, as CF and their provenance
    want them."""
    with stack.client() as c:
        r = c.post("/api/studies", json={"name": "e2e-impact", "kind": "impact", "base": SMALL_IMPACT,
                                         "sweep": {"grid": {"beta_r": [0.0, 0.2]}}})
        assert r.status_code == 201, r.text
        study = r.json()
        final = stack.wait_study(study["id"], timeout=420)
        assert final["state"] == "done", final
        cases = c.get(f"/api/studies/{study['id']}/cases").json()["items"]
        assert len({case["specimen"] for case in cases}) == 1  # one layer for both
        for case in cases:
            path = tmp_path / f"case-{case['id']}.nc"
            path.write_bytes(c.get(f"/api/cases/{case['id']}/result.nc").content)
            assert cf_problems(path) == []
            with xr.open_dataset(path) as ds:
                assert units_problems(ds) == []
                assert_case_file(ds, IMPACT, case_hash=case["hash"], params=case["params"])
                assert ds["time"].attrs["units"] == "s" and ds["projectile_velocity_z"].attrs["units"] == "m s-1"
                assert ds.sizes["time"] > 10 and float(ds["projectile_force_z"].max()) > 0
        (tmp_path / "study.nc").write_bytes(c.get(f"/api/studies/{study['id']}/dataset.nc").content)
    assert cf_problems(tmp_path / "study.nc") == []
    with xr.open_dataset(tmp_path / "study.nc") as ds:
        assert units_problems(ds) == []
        assert_provenance(ds.attrs, IMPACT)
        assert ds["projectile_force_z"].dims == ("beta_r", "time")
        for case in cases:
            assert ds["case_hash"].sel(beta_r=case["params"]["beta_r"]).item() == case["hash"]
        assert ds.attrs["seed"] == cases[0]["params"]["seed"]
        assert list(ds.attrs["param_layer_size_m"]) == SMALL_IMPACT["layer_size_m"]


def test_identical_study_is_a_cache_hit(stack):
    _run_two_case_study(stack, "e2e-first")
    study, final = _run_two_case_study(stack, "e2e-again")
    assert final["state"] == "done"
    with stack.client() as c:
        cases = c.get(f"/api/studies/{study['id']}/cases").json()["items"]
    assert all(case["cache_hit"] and case["attempts"] == [] for case in cases)


def _case_arrays(stack, study_id, tmp_path):
    """{beta_r: {variable: values}} of a finished study's cases, from their result.nc."""
    out = {}
    with stack.client() as c:
        for case in c.get(f"/api/studies/{study_id}/cases").json()["items"]:
            path = tmp_path / f"case-{case['id']}.nc"
            path.write_bytes(c.get(f"/api/cases/{case['id']}/result.nc").content)
            with xr.open_dataset(path) as ds:
                out[case["params"]["beta_r"]] = {name: ds[name].values.copy() for name in ds.data_vars}
    return out


def test_rerun_repeats_the_first_run_exactly(stack, tmp_path):
    """A reused case is only as good as a case that repeats: run again (rerun: true, in a new
    YADE child on whichever worker slot takes it), every recorded value is the same to the bit."""
    first, done = _run_two_case_study(stack, "e2e-repeat")
    again, final = _run_two_case_study(stack, "e2e-repeat", rerun=True)
    assert (done["state"], final["state"]) == ("done", "done")
    with stack.client() as c:
        cases = c.get(f"/api/studies/{again['id']}/cases").json()["items"]
    assert not any(case["cache_hit"] for case in cases) and all(case["attempts"] for case in cases)
    a, b = _case_arrays(stack, first["id"], tmp_path), _case_arrays(stack, again["id"], tmp_path)
    assert set(a) == set(b) == {0.0, 0.2}
    for beta_r in a:
        assert set(a[beta_r]) == set(b[beta_r])
        for name, values in a[beta_r].items():
            assert np.array_equal(values, b[beta_r][name], equal_nan=True), (beta_r, name)

"""Calibration studies against real workers and YADE (issue 31): a target made by grainlab itself at a known
friction angle and rolling stiffness is calibrated back; the calibration goes on when a worker is killed
in its middle; a calibration whose every trial fails says why. simulations/CALIBRATION.md gives the
landscape behind the tolerances."""

from __future__ import annotations

import signal

import pytest
import xarray as xr

from tests.stack import Stack, wait_for

# 300 grains sheared to 8 %: past the peak (about 2-4 %) into dilation, some 4 s per case on one core
BASE = {"n_particles": 300, "seed": 7}
STRAIN = 0.08
TRUTH = {"friction_angle_deg": 35.0, "beta_r": 0.3}
MATCH = {"deviatoric_stress": 1.0, "volumetric_strain": 0.5}


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory, redis_url):
    # a killed worker's case is taken up again after 5 s without its heartbeat
    stack = Stack(data_dir=tmp_path_factory.mktemp("calibration"),
                  extra_env={"GRAINLAB_HEARTBEAT_S": "1", "GRAINLAB_STALE_AFTER_S": "5"})
    stack.start_worker("w2")
    stack.start()
    yield stack
    stack.stop_all()


def targets(stack: Stack, pressures: list[float]) -> list[dict]:
    """The curves of ordinary cases at TRUTH, one per pressure, as a calibration's targets."""
    with stack.client() as c:
        r = c.post("/api/studies", json={"name": "truth", "kind": "triaxial",
                                         "base": {**BASE, **TRUTH, "axial_strain_max": STRAIN},
                                         "sweep": {"grid": {"confining_pressure_kpa": pressures}}})
        assert r.status_code == 201, r.text
        assert stack.wait_study(r.json()["id"], timeout=600)["state"] == "done"
        names = "axial_strain,deviatoric_stress,volumetric_strain"
        curves = c.get(f"/api/studies/{r.json()['id']}/curves?names={names}&max_points=60").json()["cases"]
    return [{"confining_pressure_kpa": entry["point"]["confining_pressure_kpa"],
             "curves": {n: entry["variables"][n]["values"] for n in names.split(",")}}
            for entry in sorted(curves.values(), key=lambda e: e["point"]["confining_pressure_kpa"])]


def calibrate(stack: Stack, free: dict, target: list[dict], trials: int, base: dict | None = None,
              match: dict | None = None) -> int:
    spec = {"name": "recover", "kind": "triaxial", "base": {**BASE, **(base or {})},
            "calibrate": {"free": free, "target": target, "match": match or MATCH, "trials": trials,
                          "parallel": 2}}
    with stack.client() as c:
        r = c.post("/api/studies", json=spec)
        assert r.status_code == 201, r.text
        return r.json()["id"]


def calibration(stack: Stack, study_id: int) -> dict:
    with stack.client() as c:
        return c.get(f"/api/studies/{study_id}").json()["calibration"]


def test_the_friction_angle_of_a_grainlab_target_is_found_again(two_workers):
    """One pressure, φ free, β_r known. The misfit is V-shaped in φ with its floor, 0, at the target's
    own φ (the same seed and specimen run again give the same curves); the scan in CALIBRATION.md has
    it at 0.065-0.074 five degrees away. 10 trials find φ within 2.5°."""
    target = targets(two_workers, [99.0])
    study_id = calibrate(two_workers, {"friction_angle_deg": [20, 50]}, target, trials=10,
                         base={"beta_r": TRUTH["beta_r"]})
    study = two_workers.wait_study(study_id, timeout=900)
    assert study["state"] == "done", study
    cal = calibration(two_workers, study_id)
    assert cal["proposed"] == 10 and cal["counts"] == {"done": 10}
    best = cal["best"]
    assert abs(best["params"]["friction_angle_deg"] - TRUTH["friction_angle_deg"]) <= 2.5, cal["history"]
    assert best["misfit"] == min(t["misfit"] for t in cal["history"])


def test_two_pressures_bring_a_target_back_into_its_valley_and_a_killed_worker_loses_no_trial(two_workers, tmp_path):
    """Two pressures, φ and β_r free. At 300 grains φ and β_r trade off along a valley of the misfit
    (CALIBRATION.md: from (25°, 0.8) through the target to (45°, 0.15), 0.048-0.076 on the scan's grid):
    16 trials reach it, not its one point. A worker SIGKILLed halfway costs its case an attempt, not the
    calibration a trial: the other worker and a new one finish the budget, each trial number once."""
    target = targets(two_workers, [99.0, 300.0])
    study_id = calibrate(two_workers, {"friction_angle_deg": [20, 50], "beta_r": [0.0, 1.0]}, target, trials=16)
    wait_for(lambda: calibration(two_workers, study_id)["counts"].get("done", 0) >= 6, 600, "six trials scored")
    two_workers.stop("w2", signal.SIGKILL)
    two_workers.start_worker("w3")
    study = two_workers.wait_study(study_id, timeout=1200)
    assert study["state"] == "done", study
    cal = calibration(two_workers, study_id)
    assert [t["number"] for t in cal["history"]] == list(range(16)) and cal["counts"] == {"done": 16}
    assert study["total"] == 32 and study["counts"] == {"done": 32}
    best = cal["best"]
    assert best["misfit"] <= 0.09, cal["history"]
    phi, beta = best["params"]["friction_angle_deg"], best["params"]["beta_r"]
    assert 25 <= phi <= 45 and 0.1 <= beta <= 0.8, cal["history"]
    assert set(cal["importance"]) == {"friction_angle_deg", "beta_r"}

    path = tmp_path / "study.nc"
    with two_workers.client() as c:
        path.write_bytes(c.get(f"/api/studies/{study_id}/dataset.nc").content)
    with xr.open_dataset(path) as ds:
        assert ds.sizes["trial"] == 16 and ds.sizes["confining_pressure_kpa"] == 2 and ds.sizes["target"] == 2
        assert float(ds["misfit"].min()) == pytest.approx(best["misfit"])
        assert float(ds["friction_angle_deg"].sel(trial=best["number"])) == phi
        assert ds.attrs["best_trial"] == best["number"]
        assert list(ds["target_confining_pressure_kpa"].values) == [99.0, 300.0]


def test_a_calibration_whose_every_trial_fails_says_why(tmp_path, redis_url):
    stack = Stack(data_dir=tmp_path / "stack", extra_env={"GRAINLAB_HEARTBEAT_S": "1",
                                                          "GRAINLAB_YADE_COMMAND": "false"})
    stack.start()
    try:
        target = [{"confining_pressure_kpa": 99, "curves": {"axial_strain": [0, 0.01, 0.02],
                                                             "deviatoric_stress": [0, 1e5, 1.5e5]}}]
        study_id = calibrate(stack, {"beta_r": [0.0, 1.0]}, target, trials=3, match={"deviatoric_stress": 1.0})
        study = stack.wait_study(study_id, timeout=300)
        assert study["state"] == "failed", study
        cal = calibration(stack, study_id)
        assert cal["counts"] == {"failed": 3}
        assert all(t["reason"].startswith("case ") for t in cal["history"]), cal["history"]
        assert cal["reason"].startswith("every trial failed (3)"), cal
    finally:
        stack.stop_all()

"""Execution you can trust, against real processes: cancel kills the child, a killed worker's
case is run again by another, a hung child is stopped at the time limit, priorities order the queue."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest

from simulations.runner import allocator_library
from tests.stack import Stack, wait_for

LONG = {"n_particles": 1000, "axial_strain_max": 0.3}


def yade_children(stack: Stack) -> list[str]:
    """Command lines of YADE children working under this stack's data directory."""
    out = subprocess.run(["pgrep", "-af", f"{stack.data_dir}/work/"], capture_output=True, text=True)
    return [line for line in out.stdout.splitlines() if "yade" in line]


def running_case(stack: Stack, study_id: int, phase: str = "shear"):
    with stack.client() as c:
        cases = c.get(f"/api/studies/{study_id}/cases").json()["items"]
    return next((x for x in cases if x["state"] == "running" and x["status"].get("phase") == phase
                 and x["progress"] > 0), None)


@pytest.fixture
def fresh_stack(tmp_path, redis_url):
    s = Stack(data_dir=tmp_path / "stack").start()
    yield s
    s.stop_all()


def submit(stack: Stack, base: dict, name: str = "exec", sweep=None, priority: int = 0, **more) -> dict:
    body = {"name": name, "kind": "triaxial", "base": base, "priority": priority, **more}
    if sweep:
        body["sweep"] = sweep
    with stack.client() as c:
        r = c.post("/api/studies", json=body)
    assert r.status_code == 201, r.text
    return r.json()


def test_cancel_kills_the_running_child_within_5_seconds(fresh_stack):
    study = submit(fresh_stack, LONG, sweep={"grid": {"beta_r": [0.0, 0.2]}})
    case = wait_for(lambda: running_case(fresh_stack, study["id"]), 240, "a running case")
    assert yade_children(fresh_stack)
    with fresh_stack.client() as c:
        t0 = time.monotonic()
        assert c.post(f"/api/studies/{study['id']}/cancel").status_code == 200
    wait_for(lambda: not yade_children(fresh_stack), 5, "the YADE child gone", step=0.1)
    assert time.monotonic() - t0 < 5
    final = fresh_stack.wait_study(study["id"], timeout=30)
    assert final["state"] == "cancelled" and final["counts"] == {"cancelled": 2}
    with fresh_stack.client() as c:
        attempts = c.get(f"/api/cases/{case['id']}").json()["attempts"]
    assert wait_for(lambda: attempts[-1]["outcome"] == "cancelled" or
                    fresh_stack.client().get(f"/api/cases/{case['id']}").json()["attempts"][-1]["outcome"]
                    == "cancelled", 10, "the attempt closed as cancelled")


def test_cancelling_every_waiting_case_stops_the_specimen_preparation(fresh_stack):
    study = submit(fresh_stack, {"n_particles": 4000, "axial_strain_max": 0.01}, name="cancel-prep")
    with fresh_stack.client() as c:
        case = wait_for(lambda: next((x for x in c.get(f"/api/studies/{study['id']}/cases").json()["items"]
                                      if x["state"] == "preparing" and x["status"]), None),
                        120, "the specimen being prepared")
        assert yade_children(fresh_stack)
        assert c.post(f"/api/studies/{study['id']}/cancel").status_code == 200
        wait_for(lambda: not yade_children(fresh_stack), 15, "the preparing YADE child gone", step=0.2)
        # the worker closes the specimen after its child has exited, so the record may lag by a moment
        specimen = wait_for(lambda: (lambda s: s if s["state"] != "preparing" else None)(
            c.get(f"/api/specimens/{case['specimen']}").json()), 15, "the specimen closed", step=0.2)
    # back to pending, not failed: a later study with the same specimen prepares it afresh
    assert specimen["state"] == "pending" and "cancelled" in specimen["reason"], specimen


def test_a_worker_killed_mid_case_is_replaced_and_the_case_completes(fresh_stack):
    study = submit(fresh_stack, {"n_particles": 600, "axial_strain_max": 0.15})
    case = wait_for(lambda: running_case(fresh_stack, study["id"]), 240, "a running case")
    fresh_stack.stop("worker", sig=signal.SIGKILL)
    wait_for(lambda: not yade_children(fresh_stack), 10, "the orphaned YADE child gone")
    fresh_stack.start_worker("worker2")
    final = fresh_stack.wait_study(study["id"], timeout=300)
    assert final["state"] == "done", final
    with fresh_stack.client() as c:
        attempts = c.get(f"/api/cases/{case['id']}").json()["attempts"]
    assert [a["outcome"] for a in attempts] == ["lost", "done"]
    assert "stopped beating" in attempts[0]["reason"]


def test_a_hung_child_is_killed_at_the_time_limit(tmp_path, redis_url):
    # A YADE launcher that never returns stands in for a hung simulation.
    hang = tmp_path / "hang"
    hang.write_text("#!/bin/sh\necho 'pretending to compute'\nexec sleep 600\n")
    hang.chmod(0o755)
    # its version given: asked, it would hang too, and hold the worker's first beacon back
    stack = Stack(data_dir=tmp_path / "stack", extra_env={"GRAINLAB_YADE_COMMAND": str(hang),
                                                          "GRAINLAB_YADE_VERSION": "2023.02a",
                                                          "GRAINLAB_CASE_TIME_LIMIT_S": "3",
                                                          "GRAINLAB_MAX_STALLED_ATTEMPTS": "1"}).start()
    try:
        study = submit(stack, {"n_particles": 300})
        final = stack.wait_study(study["id"], timeout=60)
        with stack.client() as c:
            case = c.get(f"/api/studies/{study['id']}/cases").json()["items"][0]
        assert final["state"] == "failed"
        assert "time limit" in case["reason"] or "time limit" in (case["attempts"] or [{}])[-1].get("reason", "")
        assert not subprocess.run(["pgrep", "-f", str(hang)], capture_output=True).stdout
    finally:
        stack.stop_all()


def test_a_crashing_child_fails_the_case_with_yades_reason(tmp_path, redis_url):
    crash = tmp_path / "crash"
    crash.write_text("#!/bin/sh\necho 'RuntimeError: simulated YADE crash' >&2\nexit 7\n")
    crash.chmod(0o755)
    stack = Stack(data_dir=tmp_path / "stack", extra_env={"GRAINLAB_YADE_COMMAND": str(crash)}).start()
    try:
        study = submit(stack, {"n_particles": 300}, sweep={"grid": {"beta_r": [0, 0.2]}})
        final = stack.wait_study(study["id"], timeout=60)
        assert final["state"] == "failed" and final["counts"] == {"failed": 2}
        with stack.client() as c:
            cases = c.get(f"/api/studies/{study['id']}/cases").json()["items"]
        assert all("simulated YADE crash" in x["reason"] for x in cases), [x["reason"] for x in cases]
    finally:
        stack.stop_all()


def test_priority_orders_cases_across_studies(stack):
    small = {"n_particles": 300, "axial_strain_max": 0.02}
    # the blocker occupies the only worker (its own specimen, then a long shear) while the others queue
    blocker = submit(stack, {"n_particles": 600, "axial_strain_max": 0.3, "seed": 4242}, name="blocker")
    with stack.client() as c:
        wait_for(lambda: c.get(f"/api/studies/{blocker['id']}").json()["state"] == "running", 420,
                 "the blocker running")
    low = submit(stack, {**small, "seed": 1}, name="low", priority=0, sweep={"grid": {"beta_r": [0.01, 0.02]}})
    high = submit(stack, {**small, "seed": 1}, name="high", priority=9, sweep={"grid": {"beta_r": [0.03, 0.04]}})
    for study in (blocker, low, high):
        assert stack.wait_study(study["id"], timeout=300)["state"] == "done"
    with stack.client() as c:
        def starts(study):
            return [c.get(f"/api/cases/{x['id']}").json()["attempts"][0]["started_at"] for x in study["cases"]]
        assert max(starts(high)) < min(starts(low))


def test_a_preparation_can_have_threads_of_its_own(tmp_path, redis_url):
    # GRAINLAB_PREPARE_THREADS: a study's cases wait for their preparation, which may then use
    # both cores; the cases keep GRAINLAB_YADE_THREADS (1). A launcher that notes its threads
    # and its preloaded library (jemalloc by default: GRAINLAB_YADE_ALLOCATOR) and runs the real
    # YADE shows what each child got.
    calls = tmp_path / "calls"
    launcher = tmp_path / "yade-noting"
    launcher.write_text("#!/bin/sh\n[ \"$1\" = --version ] && exec yade --version\n"   # the worker's version probe
                        "for job; do :; done\n"   # the last argument: the job file
                        f"mode=$(grep -o '\"mode\": *\"[a-z]*\"' \"$job\" | tr -d ' \"')\n"
                        f'echo "$OMP_NUM_THREADS $mode ${{LD_PRELOAD:-none}} $*" >> {calls}\nexec yade "$@"\n')
    launcher.chmod(0o755)
    stack = Stack(data_dir=tmp_path / "stack", extra_env={"GRAINLAB_YADE_COMMAND": str(launcher),
                                                          "GRAINLAB_PREPARE_THREADS": "2"}).start()
    try:
        study = submit(stack, {"n_particles": 300, "axial_strain_max": 0.005})
        assert stack.wait_study(study["id"], timeout=180)["state"] == "done"
    finally:
        stack.stop_all()
    threads, preloads = {}, set()
    for line in calls.read_text().splitlines():
        omp, mode, preload, *argv = line.split()
        threads[mode] = (int(omp), int(argv[argv.index("-j") + 1]))
        preloads.add(preload)
    assert threads == {"mode:prepare": (2, 2), "mode:run": (1, 1)}
    assert preloads == {allocator_library("jemalloc")}

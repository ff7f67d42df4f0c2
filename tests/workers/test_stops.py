"""Stops that lose nothing (issue 29), against real workers: a SIGTERM to a worker, or `bin/stack
down`, has the running case write a checkpoint and stop, requeues it at once and counts nothing
against it; the next worker resumes it from there to the end."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import uuid

import pytest
from sqlalchemy import create_engine
from sqlalchemy.orm import Session

from storage import cases as case_store
from tests.stack import ROOT, Stack, stack_env, wait_for
from tests.workers.test_execution import running_case, submit, yade_children

# a small case whose shear runs some 25-50 s on one core: long enough to be stopped in the middle;
# to a strain where the box still holds its grains
SHORT = {"n_particles": 600, "axial_strain_max": 0.3, "shear_renewal_steps": 200}
STACK_PORT = 8745  # bin/stack's API: a fixed port, as `make up` has


def attempts(stack: Stack, case_id: int) -> list[dict]:
    with stack.client() as c:
        return c.get(f"/api/cases/{case_id}").json()["attempts"]


def infra_failures(data_dir, case_id: int) -> int:
    """storage/cases.infra_failures over the stack's own SQLite database."""
    engine = create_engine(f"sqlite:///{data_dir / 'grainlab.sqlite'}")
    try:
        with Session(engine) as session:
            return case_store.infra_failures(session=session, case_id=case_id)
    finally:
        engine.dispose()


@pytest.mark.parametrize("target", ["main", "group"])
def test_sigterm_to_a_worker_interrupts_its_case_and_the_next_worker_completes_it(tmp_path, redis_url, target):
    stack = Stack(data_dir=tmp_path / "stack").start()
    try:
        study = submit(stack, SHORT, name="sigterm")
        case = wait_for(lambda: running_case(stack, study["id"]), 240, "a running case")
        worker = stack.procs.pop("worker")
        t0 = time.monotonic()
        if target == "main":  # the main process alone, as `docker compose stop` and `make down` do
            os.kill(worker.pid, signal.SIGTERM)
        else:  # main and pool processes at once, as systemd or Slurm do
            os.killpg(worker.pid, signal.SIGTERM)
        worker.wait(timeout=30)
        stopped_s = time.monotonic() - t0
        assert not yade_children(stack)
        with stack.client() as c:
            queued = c.get(f"/api/cases/{case['id']}").json()
            assert c.get(f"/api/studies/{study['id']}").json()["state"] in ("queued", "running")
        assert queued["state"] == "queued" and "interrupted" in queued["reason"], queued
        assert [a["outcome"] for a in queued["attempts"]] == ["interrupted"]
        stopped = queued["attempts"][0]
        assert stopped["ended_at"] and "stop" in stopped["reason"] and "at a checkpoint" in stopped["reason"]
        assert queued["progress"] == stopped["checkpoint"]["fraction"] > 0   # where it will resume

        stack.start_worker("worker2")  # the message went back to the queue: nothing re-sends it
        final = stack.wait_study(study["id"], timeout=300)
        assert final["state"] == "done", final
        first, second = attempts(stack, case["id"])
        assert (first["outcome"], second["outcome"]) == ("interrupted", "done")
        assert second["resumed_from"]["iteration"] == first["checkpoint"]["iteration"], (first, second)
        assert infra_failures(stack.data_dir, case["id"]) == 0
        assert stopped_s < 15, f"the worker took {stopped_s:.1f} s to stop"
    finally:
        stack.stop_all()


def test_a_sigterm_while_a_specimen_is_prepared_puts_it_back_to_pending(tmp_path, redis_url):
    stack = Stack(data_dir=tmp_path / "stack").start()
    try:
        study = submit(stack, {"n_particles": 4000, "axial_strain_max": 0.005}, name="sigterm-prep")
        with stack.client() as c:
            case = wait_for(lambda: next((x for x in c.get(f"/api/studies/{study['id']}/cases").json()["items"]
                                          if x["state"] == "preparing" and x["status"]), None),
                            120, "the specimen being prepared")
            worker = stack.procs.pop("worker")
            os.kill(worker.pid, signal.SIGTERM)
            worker.wait(timeout=30)
            specimen = c.get(f"/api/specimens/{case['specimen']}").json()
            waiting = c.get(f"/api/cases/{case['id']}").json()
        assert not yade_children(stack)
        assert specimen["state"] == "pending" and "interrupted" in specimen["reason"], specimen
        assert waiting["state"] == "queued" and waiting["attempts"] == [], waiting
    finally:
        stack.stop_all()


def bin_stack(command: str, env: dict[str, str], home) -> subprocess.CompletedProcess:
    """The product's bin/stack, run from a folder of its own beside this checkout's .venv: its
    `install` step finds nothing to do there, and the code it starts is this checkout's (PYTHONPATH)."""
    return subprocess.run([str(home / "bin" / "stack"), command], env=env, capture_output=True, text=True,
                          timeout=180)


def test_stack_down_during_a_study_then_up_loses_nothing(tmp_path, redis_url):
    home = tmp_path / "checkout"
    (home / "bin").mkdir(parents=True)
    shutil.copy2(ROOT / "bin" / "stack", home / "bin" / "stack")
    (home / ".venv").symlink_to((ROOT / ".venv").resolve())
    data = tmp_path / "var"
    env = stack_env(data, f"stops-{uuid.uuid4().hex[:8]}", GRAINLAB_PORT=str(STACK_PORT),
                    GRAINLAB_WORKER_CONCURRENCY="2", PYTHONPATH=str(ROOT))
    stack = Stack(data_dir=data, port=STACK_PORT, queue=env["GRAINLAB_QUEUE"])  # a client of that stack
    up = bin_stack("up", env, home)
    assert up.returncode == 0, up.stdout + up.stderr
    downs = []
    try:
        study = submit(stack, SHORT, name="down-up", sweep={"grid": {"beta_r": [0.0, 0.2, 0.1]}})
        for _ in range(2):  # stopped twice during the study: more than nothing, fewer than max_infra_retries
            wait_for(lambda: running_case(stack, study["id"]), 240, "a running case")
            t0 = time.monotonic()
            down = bin_stack("down", env, home)
            downs.append(time.monotonic() - t0)
            assert down.returncode == 0, down.stdout + down.stderr
            assert not yade_children(stack)
            assert not (data / "run" / "worker.pid").exists()
            up = bin_stack("up", env, home)
            assert up.returncode == 0, up.stdout + up.stderr
        final = stack.wait_study(study["id"], timeout=600)
        every = [attempts(stack, x["id"]) for x in study["cases"]]
        outcomes = [a["outcome"] for tries in every for a in tries]
        # the CLI's table counts each case's attempts and says which were interrupted
        status = subprocess.run([sys.executable, "-m", "client.cli", "--url", stack.url, "status", str(study["id"])],
                                cwd=ROOT, capture_output=True, text=True, timeout=60)
    finally:
        bin_stack("down", env, home)
    assert final["state"] == "done" and final["counts"] == {"done": 3}, final
    assert "lost" not in outcomes and "failed" not in outcomes, outcomes
    assert outcomes.count("interrupted") >= 2 and outcomes.count("done") == 3, outcomes
    # the next attempt resumed where a stopped one wrote its checkpoint; one stopped before its first
    # (its child still starting) left none, and the next started from the beginning
    pairs = [(before, after) for tries in every for before, after in zip(tries, tries[1:])]
    for before, after in pairs:
        mark = (before["checkpoint"] or {}).get("iteration")
        assert (after["resumed_from"] or {}).get("iteration") == mark, (before, after)
    assert any(after["resumed_from"] for _, after in pairs), pairs
    assert all(infra_failures(data, x["id"]) == 0 for x in study["cases"])
    assert max(downs) < 30, downs
    assert "ATTEMPTS" in status.stdout and " interrupted, " in status.stdout and " resumed)" in status.stdout, \
        status.stdout
    print(f"bin/stack down took {', '.join(f'{s:.1f}' for s in downs)} s")

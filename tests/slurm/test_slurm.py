"""Pilot workers on a real one-node Slurm cluster (tests/slurm/cluster.py), submitted by
`grainlab workers slurm` (workers/slurm.py) against a throwaway stack's API, database and queue:
a study finishes on them, and a case longer than a job's walltime finishes across jobs, each one
stopped before its end leaving the case at a checkpoint for the next (docs/cluster.md, "Slurm")."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.slurm.cluster import SlurmCluster, why_not_available
from tests.stack import ROOT, Stack

SKIP = why_not_available()
pytestmark = pytest.mark.skipif(SKIP is not None, reason=SKIP or "")
FAST_CHECKPOINTS = {"GRAINLAB_CHECKPOINT_INTERVAL_S": "1", "GRAINLAB_CHECKPOINT_MAX_SHARE": "1"}


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    cluster = SlurmCluster(tmp_path_factory.mktemp("slurm")).start()
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture
def stack(tmp_path, redis_url):
    s = Stack(data_dir=tmp_path / "stack", extra_env=FAST_CHECKPOINTS).start_api_alone()
    try:
        yield s
    finally:
        s.stop_all()


def pilots(stack: Stack, slurm: SlurmCluster, *args: str) -> subprocess.CompletedProcess:
    """`grainlab workers slurm ARGS` from a login shell of this deployment (its GRAINLAB_ settings)."""
    return subprocess.run([sys.executable, "-m", "client.cli", "workers", "slurm", *args,
                           "--folder", str(stack.data_dir / "slurm")], cwd=ROOT, env={**stack.env, **slurm.env},
                          capture_output=True, text=True, timeout=60)


def submit(stack: Stack, spec: dict) -> dict:
    with stack.client() as c:
        r = c.post("/api/studies", json=spec)
        assert r.status_code == 201, r.text
        return r.json()


def job_logs(stack: Stack) -> dict[str, str]:
    return {p.name: p.read_text(errors="replace") for p in (stack.data_dir / "slurm").glob("worker-*.log")}


def test_a_study_finishes_on_pilot_jobs(stack, slurm):
    study = submit(stack, {"name": "slurm", "kind": "triaxial", "base": {"n_particles": 300, "axial_strain_max": 0.02},
                           "sweep": {"grid": {"beta_r": [0.0, 0.2]}}})
    done = pilots(stack, slurm, "--jobs", "2", "--time", "00:10:00", "--drain-s", "60")
    assert done.returncode == 0 and "submitted job" in done.stdout, done.stdout + done.stderr
    try:
        final = stack.wait_study(study["id"], timeout=400)
        assert final["state"] == "done" and final["counts"] == {"done": 2}, final
        logs = "\n".join(job_logs(stack).values())
        # each case was run by a Celery worker inside a Slurm job, named after it
        for case in study["cases"]:
            assert f"case {case['id']} done" in logs, logs[-3000:]
        assert "slurm-" in logs
    finally:
        slurm.cancel_all()
    slurm.wait_no_jobs(60)  # scancel's SIGTERM is the worker's warm shutdown: the jobs end


def test_a_case_longer_than_the_walltime_finishes_across_jobs(stack, slurm):
    study = submit(stack, {"name": "slurm-walltime", "kind": "triaxial",
                           "base": {"n_particles": 1000, "axial_strain_max": 0.3, "shear_renewal_steps": 200}})
    case_id = study["cases"][0]["id"]
    # one job at a time, each stopped 25 s before its minute: about 35 s of work per job
    done = pilots(stack, slurm, "--jobs", "8", "--at-once", "1", "--time", "00:01:00", "--drain-s", "25")
    assert done.returncode == 0, done.stdout + done.stderr
    try:
        final = stack.wait_study(study["id"], timeout=600)
        with stack.client() as c:
            case = c.get(f"/api/cases/{case_id}").json()
    finally:
        slurm.cancel_all()
    assert final["state"] == "done", case
    outcomes = [a["outcome"] for a in case["attempts"]]
    assert outcomes[-1] == "done" and "interrupted" in outcomes, outcomes
    assert "lost" not in outcomes and "failed" not in outcomes, outcomes
    last = case["attempts"][-1]
    assert last["resumed_from"], case["attempts"]  # from the checkpoint the stopped job left
    ran_in = [name for name, text in job_logs(stack).items() if f"case {case_id}" in text]
    assert len(ran_in) >= 2, sorted(job_logs(stack))
    assert any("the job's end is near" in text for text in job_logs(stack).values())


def test_a_submission_sbatch_refuses_gives_its_message(stack, slurm):
    done = pilots(stack, slurm, "--jobs", "1", "--time", "00:10:00", "--partition", "no-such-partition")
    assert done.returncode == 1, done.stdout + done.stderr
    assert "sbatch refused the pilots" in done.stderr and "partition" in done.stderr.lower(), done.stderr
    bad = pilots(stack, slurm, "--jobs", "1", "--time", "5 minutes")
    assert bad.returncode == 2 and "--time must be [D-]HH:MM:SS" in bad.stderr, bad.stderr

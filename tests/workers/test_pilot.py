"""A pilot worker (workers/pilot.py, what a Slurm job of `grainlab workers slurm` runs) takes no case
it is not expected to finish before its end: it leaves the case on the queue and stops by itself,
early, so its job frees its cores (docs/cluster.md, "Slurm"). Here without Slurm: the test sets the
end, GRAINLAB_WORKER_ENDS_AT, as the job's script would."""

from __future__ import annotations

import time
from datetime import datetime

from tests.stack import Stack, wait_for

SPEC = {"name": "pilot-time", "kind": "triaxial", "base": {"n_particles": 300, "axial_strain_max": 0.3},
        "sweep": {"grid": {"beta_r": [0.0, 0.3]}}}
STARTUP_S = 25.0  # the most a pilot may take to start and be ready for its first case, on a busy machine
LEFT = 0.8  # the share of the expected duration left when the case reaches the pilot: too little to take it


def _log(stack: Stack, name: str) -> str:
    return (stack.data_dir / f"{name}.log").read_text(errors="replace")


def _wall_s(attempt: dict) -> float:
    return (datetime.fromisoformat(attempt["ended_at"]) - datetime.fromisoformat(attempt["started_at"])).total_seconds()


def test_a_pilot_leaves_a_case_it_cannot_finish_and_ends_early(tmp_path, redis_url):
    stack = Stack(data_dir=tmp_path / "stack").start_api_alone()
    try:
        stack.start_worker("plain")
        with stack.client() as c:
            r = c.post("/api/studies", json=SPEC)
            assert r.status_code == 201, r.text
            study_id, (first, second) = r.json()["id"], (x["id"] for x in r.json()["cases"])
            assert c.post(f"/api/cases/{second}/cancel").json()["cancelled"]  # held back until the pilot runs
            stack.wait_study(study_id, timeout=300)
            done = c.get(f"/api/cases/{first}").json()
            assert done["state"] == "done", done
            expected = _wall_s(done["attempts"][0])  # what the pilot expects the second case to take
            stack.stop("plain")

            # the pilot's end: when the case reaches it, LEFT of the case's expected time is left
            ends_at = time.time() + STARTUP_S + LEFT * expected
            pilot = stack.start_pilot(ends_at)
            wait_for(lambda: " ready." in _log(stack, "pilot"), STARTUP_S, "the pilot's worker ready", step=0.2)
            time.sleep(max(0.0, ends_at - LEFT * expected - time.time()))
            assert c.post(f"/api/cases/{second}/retry").status_code == 200
            code = pilot.wait(timeout=60)
            stopped_at = time.time()
            left = c.get(f"/api/cases/{second}").json()
        log = _log(stack, "pilot")
        assert code == 0, log[-3000:]
        assert stopped_at < ends_at, "the pilot ran to its end instead of stopping when it met the case"
        assert f"case {second}: needs about" in log and "left to another worker" in log, log[-3000:]
        assert "the job's end is near" not in log
        assert left["state"] == "queued" and left["attempts"] == [], left  # never claimed: nothing to resume

        stack.start_worker("plain")  # the next job's worker (one without an end) takes it
        final = stack.wait_study(study_id, timeout=300)
        with stack.client() as c:
            case = c.get(f"/api/cases/{second}").json()
    finally:
        stack.stop_all()
    assert final["state"] == "done" and [a["outcome"] for a in case["attempts"]] == ["done"], case
    print(f"case of {expected:.1f} s; the pilot stopped {ends_at - stopped_at:.1f} s before its end")

"""Heartbeats and staleness by the database's clock: two workers whose clocks are ten minutes
behind and ahead of the others' (tests/skewclock) run a study side by side, each sweeping the other's
attempts, and neither takes the other's live case or preparation for lost (docs/cluster.md, "Clocks")."""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

from tests.stack import Stack, pg_schema_url

SKEW_S = 600  # far beyond the stack's stale_after_s (10 s): a beat stamped by a skewed clock would look dead or fresh
SKEWCLOCK = Path(__file__).resolve().parent.parent / "skewclock"
SPEC = {"name": "skewed-clocks", "kind": "triaxial", "base": {"n_particles": 600, "axial_strain_max": 0.08},
        "sweep": {"grid": {"beta_r": [0.0, 0.2]}}}


def skewed(seconds: int) -> dict[str, str]:
    """A worker's environment for a wall clock ``seconds`` off the host's."""
    return {"PYTHONPATH": str(SKEWCLOCK), "TEST_CLOCK_SKEW_S": str(seconds)}


def test_workers_with_skewed_clocks_do_not_take_each_others_cases_for_lost(tmp_path, redis_url):
    stack = Stack(data_dir=tmp_path / "stack", database_url=pg_schema_url(),
                  extra_env={"GRAINLAB_HEARTBEAT_S": "1"}).start_api_alone()  # a sweep every 2 s
    try:
        stack.start_worker("behind", **skewed(-SKEW_S))
        stack.start_worker("ahead", **skewed(SKEW_S))
        stack.wait_healthy(90)
        with stack.client() as c:
            r = c.post("/api/studies", json=SPEC)
            assert r.status_code == 201, r.text
            study = r.json()
        final = stack.wait_study(study["id"], timeout=420)
        with stack.client() as c:
            cases = c.get(f"/api/studies/{study['id']}/cases").json()["items"]
            specimen = c.get(f"/api/specimens/{cases[0]['specimen']}").json()
        now = datetime.now(timezone.utc)
    finally:
        stack.stop_all()
    assert final["state"] == "done" and final["counts"] == {"done": 2}, final
    for case in cases:
        assert [a["outcome"] for a in case["attempts"]] == ["done"], case["attempts"]
        # stamped by the database (on this host's clock), whichever worker wrote them
        stamps = [case["updated_at"], *(a[k] for a in case["attempts"] for k in ("started_at", "heartbeat_at"))]
        assert all(abs((now - datetime.fromisoformat(t)).total_seconds()) < SKEW_S / 2 for t in stamps), stamps
    # one case on each worker (one slot each), so each one's sweeps saw the other's live attempt
    assert len({c["attempts"][0]["worker"] for c in cases}) == 2, cases
    assert "stopped beating" not in (specimen.get("reason") or ""), specimen

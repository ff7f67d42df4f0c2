"""grainlab across hosts (issue 30): a database host (PostgreSQL and Redis), an API host and two worker
hosts, each a network namespace of this machine on a private subnet, reaching each other by address
only; the data directory is the one path they share. A study's cases run on both worker hosts.
docs/cluster.md says what each part needs of the shared data directory."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
import xarray as xr

from devkit.hosts import PG_PORT, REDIS_PORT, Cluster, why_not_buildable
from devkit.netns import Host, Network
from storage.files import sha256
from tests.stack import wait_for

# one specimen shared by four short cases: two worker hosts each take some
SPEC = {"name": "multi-host", "kind": "triaxial", "base": {"n_particles": 300, "axial_strain_max": 0.02},
        "sweep": {"grid": {"beta_r": [0.0, 0.1, 0.2, 0.3]}}}
# a longer case from the same specimen, checkpointing at each contact renewal (every 200 steps)
LONG = {"name": "partition", "kind": "triaxial",
        "base": {"n_particles": 300, "axial_strain_max": 0.1, "shear_renewal_steps": 200, "beta_r": 0.15}}
FAST_CHECKPOINTS = {"GRAINLAB_CHECKPOINT_INTERVAL_S": "1", "GRAINLAB_CHECKPOINT_MAX_SHARE": "1"}

SKIP = why_not_buildable()
pytestmark = pytest.mark.skipif(SKIP is not None, reason=SKIP or "")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("hosts"), env=FAST_CHECKPOINTS)
    try:
        c.start_database()
        c.start_grainlab()
        yield c
    finally:
        c.destroy()


def _environ(proc: subprocess.Popen) -> dict[str, str]:
    """The environment of a started part (``ip netns exec``, ``unshare`` and ``sh`` exec into it)."""
    raw = Path(f"/proc/{proc.pid}/environ").read_bytes()
    return dict(item.split("=", 1) for item in raw.decode().split("\0") if "=" in item)


def _listening(net: Network, host: Host) -> set[str]:
    """Local address:port of every TCP socket listening on ``host``."""
    out = net.exec(host, "ss", "-ltnH").stdout
    return {line.split()[3] for line in out.splitlines() if line.strip()}


def _peers(net: Network, host: Host) -> set[str]:
    """Remote address:port of every established TCP connection on ``host``."""
    out = net.exec(host, "ss", "-tnH", "state", "established").stdout
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


def test_parts_reach_each_other_by_host_address_only(cluster):
    db = f"{cluster.db.address}"
    # the db host's servers listen on its address alone: not on loopback, not on every interface
    assert _listening(cluster.net, cluster.db) == {f"{db}:{PG_PORT}", f"{db}:{REDIS_PORT}"}
    for name in ("api", *(h.name for h in cluster.workers)):
        env = _environ(cluster.procs[name])
        assert env["GRAINLAB_DATABASE_URL"] == cluster.database_url
        assert env["GRAINLAB_REDIS_URL"] == cluster.redis_url
        assert env["GRAINLAB_DATA_DIR"] == str(cluster.shared)
    # each worker host holds open connections to the db host's PostgreSQL and Redis, nothing on loopback
    for host in cluster.workers:
        peers = wait_for(lambda: (p := _peers(cluster.net, host)) >= {f"{db}:{PG_PORT}", f"{db}:{REDIS_PORT}"}
                         and p, 30, f"{host.name}'s connections to the db host")
        assert not any(p.startswith(("127.", "[::1]")) for p in peers), peers
        assert _listening(cluster.net, host) == set()  # no local Redis or database a worker could fall back to
    # a host cannot reach another's servers on its own loopback
    probe = cluster.net.exec(cluster.workers[0], sys.executable, "-c",
                             f"import socket; socket.create_connection(('127.0.0.1', {REDIS_PORT}), timeout=2)",
                             check=False)
    assert probe.returncode != 0


def test_a_study_runs_across_both_worker_hosts(cluster):
    started = time.monotonic()
    with cluster.client() as c:
        r = c.post("/api/studies", json=SPEC)
        assert r.status_code == 201, r.text
        study = r.json()
        assert len(study["cases"]) == 4

        def finished():
            s = c.get(f"/api/studies/{study['id']}").json()
            return s if s["state"] in ("done", "failed", "cancelled") else None

        # YADE children wait for a free core (tests/bin/yade): on a busy machine the study waits with them
        final = wait_for(finished, 300, f"the study finishing (logs in {cluster.logs})", step=1)
        assert final["state"] == "done", final
        cases = c.get(f"/api/studies/{study['id']}/cases").json()["items"]
        ran_on: dict[str, int] = {}
        for case in cases:
            assert case["state"] == "done" and not case["cache_hit"], case
            done = [a for a in case["attempts"] if a["outcome"] == "done"]
            assert len(done) == 1, case["attempts"]
            host = done[0]["worker"].split(":")[0]   # host:pid, the host name of the namespace it ran in
            ran_on[host] = ran_on.get(host, 0) + 1
            # the API serves the result the worker host wrote into the shared data directory
            nc = c.get(f"/api/cases/{case['id']}/result.nc")
            assert nc.status_code == 200 and nc.content[:4] == b"\x89HDF", nc.status_code
            assert (cluster.shared / "results" / f"case-{case['id']:08d}").is_dir()
        assert set(ran_on) == {h.name for h in cluster.workers}, ran_on
        # the API assembles the study's dataset from the shared files
        path = cluster.base / "dataset.nc"
        path.write_bytes(c.get(f"/api/studies/{study['id']}/dataset.nc").content)
        with xr.open_dataset(path, engine="netcdf4") as ds:
            assert list(ds["beta_r"].values) == [0.0, 0.1, 0.2, 0.3]
    # the one specimen was prepared once, on one worker host, and read by both from the shared directory
    assert len(list((cluster.shared / "specimens").glob("*.yade.gz"))) == 1
    print(f"study of 4 cases across 2 worker hosts: {time.monotonic() - started:.0f} s")


def _submit_one(c: httpx.Client, spec: dict) -> tuple[int, int]:
    """Submit a study of one case: (study id, case id)."""
    r = c.post("/api/studies", json=spec)
    assert r.status_code == 201, r.text
    return r.json()["id"], r.json()["cases"][0]["id"]


def _attempts(c: httpx.Client, case_id: int) -> list[dict]:
    return c.get(f"/api/cases/{case_id}").json()["attempts"]


def test_a_cut_off_worker_host_is_replaced_and_its_late_result_refused(cluster):
    """Issue 30 point 2: a worker host's link cut mid-case; the sweeper of the other takes its attempt for
    lost and the other host runs the case again; when the link is back, the cut-off worker's late writes
    are refused (fencing by attempt) and the finished record is the live attempt's."""
    by_name = {h.name: h for h in cluster.workers}
    with cluster.client() as c:
        study_id, case_id = _submit_one(c, LONG)

        def checkpointed():
            attempts = _attempts(c, case_id)
            last = attempts[-1] if attempts else {}
            assert last.get("outcome") in (None, "running"), f"the case ended before the cut: {attempts}"
            return last if last.get("checkpoint") else None

        first = wait_for(checkpointed, 240, "the case's first checkpoint", step=0.5)
        cut = by_name[first["worker"].split(":")[0]]
        other = next(h for h in cluster.workers if h is not cut)
        log = cluster.logs / f"{cut.name}.log"
        log_before = log.read_text(errors="replace")
        run_link = ["ip", "link", "set", cut.link]
        subprocess.run([*run_link, "down"], check=True, timeout=10)
        try:
            def replaced():
                attempts = _attempts(c, case_id)
                return attempts if len(attempts) >= 2 and attempts[-1]["outcome"] in ("running", "done") else None

            attempts = wait_for(replaced, 120, f"{other.name} taking the case over", step=0.5)
        finally:
            subprocess.run([*run_link, "up"], check=True, timeout=10)
        assert attempts[0]["outcome"] == "lost" and attempts[0]["worker"] == first["worker"], attempts
        assert attempts[-1]["worker"].split(":")[0] == other.name, attempts

        # the cut-off worker, back on the network, is told its attempt ended and stores nothing
        wait_for(lambda: "had already ended" in log.read_text(errors="replace")[len(log_before):], 180,
                 f"{cut.name} refused its late writes (its log: {log})", step=1)
        final = wait_for(lambda: (s := c.get(f"/api/studies/{study_id}").json())["state"] in
                         ("done", "failed", "cancelled") and s, 240, "the study finishing", step=1)
        assert final["state"] == "done", final
        case = c.get(f"/api/cases/{case_id}").json()
    done = [a for a in case["attempts"] if a["outcome"] == "done"]
    assert len(done) == 1 and done[0]["worker"].split(":")[0] == other.name, case["attempts"]
    assert case["attempts"][0]["outcome"] == "lost", case["attempts"]  # not turned done by its late result
    # it went on from a checkpoint: the cut-off host's child, which still sees the shared directory, leaves the
    # case's checkpoints when it ends (the workers' jobs keep them), and only a stored result removes them
    assert done[0].get("resumed_from"), case["attempts"]
    wait_for(lambda: not (cluster.shared / "checkpoints" / f"case-{case_id:08d}").exists(), 30,
             "the case's checkpoints removed once it is done")
    folder = cluster.shared / "results" / f"case-{case_id:08d}"
    files = sorted(p.name for p in folder.glob("*.nc"))
    assert files == [f"attempt-{done[0]['number']:03d}.nc"], files  # no late file of the stale attempt
    with cluster.client() as c:  # the record is the live attempt's file, whole
        served = cluster.base / "partition.nc"
        served.write_bytes(c.get(f"/api/cases/{case_id}/result.nc").content)
    assert sha256(served) == sha256(folder / files[0])
    assert case["summary"].get("peak_deviatoric_stress"), case["summary"]


DB_CUT = {"name": "db-cut", "kind": "triaxial", "base": {**LONG["base"], "beta_r": 0.25}}
DB_CUT_S = 45.0  # far longer than the stacks' GRAINLAB_STALE_AFTER_S (10 s): no beat gets through meanwhile


def test_a_cut_off_database_host_pauses_the_service_and_loses_nothing(cluster):
    """Issue 30 point 2: the database host's link (PostgreSQL and Redis) cut for longer than a heartbeat
    takes to go stale, while a case runs. The API answers 503 meanwhile; the case's child runs on, and
    once the link is back the case ends in its first attempt, taken for lost by no sweep, its result stored."""
    with cluster.client() as c:
        study_id, case_id = _submit_one(c, DB_CUT)

        def running():
            attempts = _attempts(c, case_id)
            return attempts[-1] if attempts and attempts[-1]["outcome"] == "running" else None

        ran_on = wait_for(running, 240, "the case running", step=0.5)["worker"].split(":")[0]
        log = cluster.logs / f"{ran_on}.log"
        log_before = len(log.read_text(errors="replace"))
        link = ["ip", "link", "set", cluster.db.link]
        subprocess.run([*link, "down"], check=True, timeout=10)
        cut = time.monotonic()
        try:
            answer = c.get(f"/api/studies/{study_id}", timeout=60)
            answered_in = time.monotonic() - cut
            time.sleep(max(0.0, DB_CUT_S - (time.monotonic() - cut)))
        finally:
            subprocess.run([*link, "up"], check=True, timeout=10)
        assert answer.status_code == 503 and "unreachable" in answer.json()["detail"], answer.text
        assert answer.headers["Retry-After"] == "5" and answered_in < 30, answered_in

        final = wait_for(lambda: (s := c.get(f"/api/studies/{study_id}").json())["state"] in
                         ("done", "failed", "cancelled") and s, 300, "the study finishing", step=1)
        assert final["state"] == "done", final
        case = c.get(f"/api/cases/{case_id}").json()
        nc = c.get(f"/api/cases/{case_id}/result.nc")
    assert [a["outcome"] for a in case["attempts"]] == ["done"], case["attempts"]
    assert nc.status_code == 200 and nc.content[:4] == b"\x89HDF"
    # the worker noticed the outage and went on (a skipped beat, or a result stored once the link was back)
    assert "the database is unreachable" in log.read_text(errors="replace")[log_before:]

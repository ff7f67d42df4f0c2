"""Faults injected into the real stack (Celery worker, Redis, API, YADE children): each test ends with
every case done or failed with a reason, no duplicate results, and every stored file matching its checksum."""

from __future__ import annotations

import shutil
import signal
import subprocess
import threading
import time

import pytest

from client.api import Client
from tests.stack import TOKEN, Stack

from .common import RedisServer, cases_of, check, health, running_case, states, submit, wait_for


@pytest.fixture
def private_redis(tmp_path):
    server = RedisServer(tmp_path / "redis").start()
    yield server
    server.stop()


@pytest.fixture
def fresh_stack(tmp_path, redis_url):
    s = Stack(data_dir=tmp_path / "stack").start()
    yield s
    s.stop_all()


def test_redis_stopped_and_restarted_mid_study(tmp_path, private_redis):
    """The broker loses everything it held (no persistence); the database is the record, so the sweeper
    sends what is still queued once Redis is back, and the worker reconnects by itself."""
    stack = Stack(data_dir=tmp_path / "stack", redis_url=private_redis.url).start()
    try:
        study = submit(stack, name="redis-restart", sweep={"grid": {"beta_r": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]}})
        wait_for(lambda: running_case(stack, study["id"]), 120, "a running case", step=0.1)
        private_redis.stop()
        before = states(stack, study["id"])
        assert before.get("queued", 0) >= 3, before  # their messages die with the broker
        outage_start = time.time()
        status, body = health(stack)
        assert status == 503 and body["broker"].startswith("down"), body
        # Submitting while the broker is down still records the study (201); it is sent later.
        t0 = time.monotonic()
        during = submit(stack, {"beta_r": 0.7}, name="during-outage")
        assert time.monotonic() - t0 < 20
        time.sleep(4)
        private_redis.start()  # the same port, empty: every queued message is gone
        outage_s = time.time() - outage_start
        wait_for(lambda: health(stack)[0] == 200, 30, "the worker's beacon back after the restart")
        for sid in (study["id"], during["id"]):
            assert stack.wait_study(sid, timeout=240)["state"] == "done", cases_of(stack, sid)
        report = check(stack, [study["id"], during["id"]], "fault", "Redis stopped and restarted mid-study",
                       outage_s=round(outage_s, 1), queued_at_outage=before.get("queued", 0) + 1)
        assert report["done"] == 7
        log = (stack.data_dir / "worker.log").read_text()
        assert "Connection to broker lost" in log and log.count("Connected to redis://") >= 2  # it reconnected
        assert "re-sent" in log.split("Connection to broker lost", 1)[1]  # the sweeper, not the broker, had them
    finally:
        stack.stop_all()


def test_api_restarted_mid_study_loses_nothing_and_clients_reconnect(fresh_stack):
    """The API is killed (SIGKILL, then a clean SIGTERM) twice while a study runs; a Python client waiting
    on the study rides through both restarts, and every case completes."""
    stack = fresh_stack
    gl = Client(stack.url, TOKEN, retries=30, backoff=0.3, backoff_max=2.0)
    study = gl.submit({"name": "api-restart", "kind": "triaxial", "base": {"n_particles": 300,
                                                                          "axial_strain_max": 0.03},
                       "sweep": {"grid": {"beta_r": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]}}})
    outcome: dict = {}

    def follow() -> None:
        try:
            outcome["study"] = gl.wait(study["id"], progress=False, interval=0.5, timeout=240)
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            outcome["error"] = exc

    waiter = threading.Thread(target=follow, daemon=True)
    waiter.start()
    restarts = 0
    for sig in (signal.SIGKILL, signal.SIGTERM):
        wait_for(lambda: running_case(stack, study["id"]) or "study" in outcome, 120, "a running case", step=0.1)
        if "study" in outcome:  # finished already (a fast machine): one restart mid-study is what counts
            break
        stack.stop("api", sig=sig)
        time.sleep(2)  # the client meets connection errors meanwhile
        stack.start_api()
        restarts += 1
        wait_for(lambda: _up(stack), 30, "the API back")
    waiter.join(timeout=300)
    assert "error" not in outcome, outcome.get("error")
    assert outcome["study"]["state"] == "done" and restarts >= 1
    # A second client, and a result download through the restarted API
    with stack.client() as c:
        for case in cases_of(stack, study["id"]):
            r = c.get(f"/api/cases/{case['id']}/result.nc")
            assert r.status_code == 200 and r.content[:4] == b"\x89HDF"
    gl.close()
    check(stack, [study["id"]], "fault", "API killed/restarted mid-study (client waiting)", restarts=restarts)


def _up(stack: Stack) -> bool:
    try:
        return health(stack)[0] == 200
    except Exception:  # noqa: BLE001 - down, or not answering yet
        return False


def _mount_tmpfs(path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


def test_disk_full_for_results_fails_the_case_cleanly(tmp_path, redis_url):
    """``results/`` on a tiny filesystem: one case is stored, then the filesystem is filled; the next case
    fails saying the filesystem is full, leaves no partial file, and the stored files are untouched.
    Once space is freed, a retry stores the result."""
    data = tmp_path / "stack"
    if not _mount_tmpfs(data / "results", "2m"):
        pytest.skip("cannot mount a tmpfs here (not root, or no mount privilege)")
    stack = Stack(data_dir=data)
    try:
        stack.start()
        first = submit(stack, name="before-full")
        assert stack.wait_study(first["id"], timeout=120)["state"] == "done"
        filler = data / "results" / "filler.bin"
        subprocess.run(["dd", "if=/dev/zero", f"of={filler}", "bs=4k"], capture_output=True)
        assert shutil.disk_usage(data / "results").free < 8192
        second = submit(stack, {"beta_r": 0.3}, name="disk-full")
        assert stack.wait_study(second["id"], timeout=120)["state"] == "failed"
        case = cases_of(stack, second["id"])[0]
        assert "result not stored" in case["reason"] and "filesystem is full" in case["reason"], case["reason"]
        assert not list((data / "results").rglob("*.tmp"))
        assert not list((data / "results" / f"case-{case['id']:08d}").glob("*.nc"))
        with stack.client() as c:
            assert c.get(f"/api/cases/{case['id']}/result.nc").status_code == 409
            assert c.get(f"/api/cases/{first['cases'][0]['id']}/result.nc").status_code == 200
        check(stack, [first["id"], second["id"]], "fault", "disk full while writing a result (tmpfs)",
              allow_failed=True)
        filler.unlink()
        with stack.client() as c:
            assert c.post(f"/api/cases/{case['id']}/retry").status_code == 200
        assert stack.wait_study(second["id"], timeout=120)["state"] == "done"
        check(stack, [first["id"], second["id"]], "fault", "retry after the disk was freed")
    finally:
        stack.stop_all()
        subprocess.run(["umount", "-l", str(data / "results")], capture_output=True)


@pytest.mark.parametrize("blocked", ["results", "work"])
def test_a_data_directory_refusing_writes_fails_cases_with_a_reason(tmp_path, redis_url, blocked):
    """``results`` (where files are stored) or ``work`` (the children's scratch) is a plain file, so every
    write under it fails (as root, chmod would not stop us): cases fail with a clear reason, never hang
    or look like lost workers; once the directory is usable again, a retry completes them."""
    data = tmp_path / "stack"
    stack = Stack(data_dir=data).start()
    try:
        # a specimen stored before the fault: it must stay intact
        before = submit(stack, name="before")
        assert stack.wait_study(before["id"], timeout=120)["state"] == "done"
        target = data / blocked
        shutil.rmtree(target, ignore_errors=True) if blocked == "work" else None
        if blocked == "results":
            shutil.move(str(target), str(data / "results.saved"))
        target.write_text("not a directory\n")
        study = submit(stack, {"seed": 7}, name=f"{blocked}-refused")
        final = stack.wait_study(study["id"], timeout=120)
        assert final["state"] == "failed", final
        reasons = [c["reason"] for c in cases_of(stack, study["id"])]
        words = "result not stored" if blocked == "results" else "work directory"
        assert all(words in r and "Not a directory" in r for r in reasons), reasons
        target.unlink()
        if blocked == "results":
            shutil.move(str(data / "results.saved"), str(target))
        check(stack, [before["id"], study["id"]], "fault", f"'{blocked}' refusing writes (ENOTDIR)",
              allow_failed=True)
        with stack.client() as c:
            for case in cases_of(stack, study["id"]):
                assert c.post(f"/api/cases/{case['id']}/retry").status_code == 200
        assert stack.wait_study(study["id"], timeout=180)["state"] == "done"
        check(stack, [before["id"], study["id"]], "fault", f"retry after '{blocked}' was usable again")
    finally:
        stack.stop_all()


def test_two_workers_racing_for_the_same_specimen_prepare_it_once(tmp_path, redis_url):
    """Three studies submitted at once, all starting from one specimen, two workers: the specimen is
    prepared once (one 'PREPARING' log line, one preparation attempt), and every case runs from it."""
    stack = Stack(data_dir=tmp_path / "stack").start()
    try:
        stack.start_worker("worker2")
        wait_for(lambda: " ready." in (stack.data_dir / "worker2.log").read_text(), 60, "the second worker ready")
        bodies = [{"beta_r": b} for b in (0.0, 0.1, 0.2)]
        studies: list[dict] = []
        barrier = threading.Barrier(len(bodies))

        def go(base: dict) -> None:
            barrier.wait()
            studies.append(submit(stack, {**base, "seed": 11}, name="race"))

        threads = [threading.Thread(target=go, args=(b,)) for b in bodies]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        specimen_ids = {c["specimen"] for s in studies for c in s["cases"]}
        assert len(specimen_ids) == 1
        specimen = specimen_ids.pop()
        for s in studies:
            assert stack.wait_study(s["id"], timeout=240)["state"] == "done"
        logs = "".join((stack.data_dir / f"{w}.log").read_text() for w in ("worker", "worker2"))
        prepared = logs.count(f"specimen {specimen}: PREPARING")
        declined = logs.count(f"specimen {specimen}: not preparing")
        assert prepared == 1, prepared
        ran_on = {a["worker"] for s in studies for c in cases_of(stack, s["id"]) for a in c["attempts"]}
        check(stack, [s["id"] for s in studies], "fault", "two workers racing for one specimen",
              preparations=prepared, declined=declined, workers_used=len(ran_on))
    finally:
        stack.stop_all()

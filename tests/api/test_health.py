"""GET /api/health against real workers: how soon one that stops, or is killed, is no longer counted."""

from __future__ import annotations

import signal
import time

import httpx

from tests.stack import Stack, wait_for

BEAT_S = 2.0
BEACON_BEATS = 3  # workers/app.py: the beacon lasts this many beats


def _no_worker(stack: Stack) -> bool:
    r = httpx.get(f"{stack.url}/api/health", timeout=5)
    return r.status_code == 503 and r.json()["workers"] == []


def test_a_stopped_or_killed_worker_leaves_health_within_its_bound(tmp_path, redis_url):
    stack = Stack(data_dir=tmp_path / "stack", extra_env={"GRAINLAB_HEARTBEAT_S": str(BEAT_S)}).start()
    try:
        stack.stop("worker")  # SIGTERM, returns once it has exited: it said goodbye
        wait_for(lambda: _no_worker(stack), 1.0, "the stopped worker gone from /api/health", step=0.1)
        stack.start_worker("worker2")
        stack.wait_healthy()
        killed = time.monotonic()
        stack.stop("worker2", signal.SIGKILL)  # no goodbye: its beacon expires
        bound = BEAT_S * BEACON_BEATS
        wait_for(lambda: _no_worker(stack), bound + 1.0, "the killed worker gone from /api/health", step=0.1)
        assert time.monotonic() - killed <= bound + 1.0
    finally:
        stack.stop_all()

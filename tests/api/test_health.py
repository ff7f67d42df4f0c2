"""GET /api/health against real workers: how soon one that stops, or is killed, is no longer counted, and
the YADE version each reports."""

from __future__ import annotations

import signal
import time

import httpx

from core.fleet import BEACON_BEATS  # the beacon lasts this many beats
from tests.stack import Stack, wait_for

BEAT_S = 2.0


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


def _health(stack: Stack) -> dict:
    return httpx.get(f"{stack.url}/api/health", timeout=5).json()


def _versions(stack: Stack) -> list[str]:
    return sorted((w["yade_version"] or "") for w in _health(stack)["worker_details"])


def test_health_shows_each_workers_yade_version_and_the_fleets(tmp_path, redis_url):
    # a faked mixed fleet (GRAINLAB_YADE_VERSION): two workers on one version, one on another
    stack = Stack(data_dir=tmp_path / "stack", extra_env={"GRAINLAB_HEARTBEAT_S": "1"}).start_api_alone()
    try:
        assert _health(stack)["yade_version"] is None  # no worker of this queue ever reported one
        stack.start_worker("old", GRAINLAB_YADE_VERSION="2023.02a-fake")
        stack.start_worker("new1", GRAINLAB_YADE_VERSION="2024.1-fake")
        stack.start_worker("new2", GRAINLAB_YADE_VERSION="2024.1-fake")
        wait_for(lambda: len(_health(stack)["workers"]) == 3, 90, "three workers in /api/health")
        health = _health(stack)
        assert health["ok"] and sorted(w["name"] for w in health["worker_details"]) == health["workers"]
        assert _versions(stack) == ["2023.02a-fake", "2024.1-fake", "2024.1-fake"]
        assert health["yade_version"] == "2024.1-fake"  # the most common
        stack.stop("new1")
        stack.stop("new2")
        assert _versions(stack) == ["2023.02a-fake"] and _health(stack)["yade_version"] == "2023.02a-fake"
        time.sleep(1.5)  # a beat of "old" after the others': the last version reported is its
        stack.stop("old")
        health = _health(stack)
        assert health["workers"] == [] and health["yade_version"] == "2023.02a-fake"  # kept after they left
    finally:
        stack.stop_all()

"""The YADE version a worker reports: asked of its launcher once (or set by GRAINLAB_YADE_VERSION), and
the fleet's version the API hashes new cases with, from the workers' beacons in a real Redis."""

from __future__ import annotations

import subprocess
import uuid

import pytest
import redis

from core import fleet
from simulations.runner import child_env, launcher_yade_version


def test_the_launchers_version_is_the_one_its_children_report(tmp_path):
    script = tmp_path / "version.py"
    script.write_text("from yade.config import version\nprint('VERSION=' + version)\n")
    child = subprocess.run(["yade", "-n", "-x", str(script)], env=child_env(1, "system"), capture_output=True,
                           text=True, timeout=300)
    reported = next(line.split("=", 1)[1] for line in child.stdout.splitlines() if line.startswith("VERSION="))
    launcher_yade_version.cache_clear()
    assert launcher_yade_version("yade") == reported.strip()


def test_the_setting_overrides_the_probe_and_a_silent_launcher_has_no_version(tmp_path):
    assert launcher_yade_version("yade", "2099.01-fake") == "2099.01-fake"
    assert launcher_yade_version(str(tmp_path / "no-such-yade")) is None
    mute = tmp_path / "mute-yade"
    mute.write_text("#!/bin/sh\necho 'no version here'\n")
    mute.chmod(0o755)
    assert launcher_yade_version(str(mute)) is None


@pytest.fixture
def client(redis_url):
    c = redis.Redis.from_url(redis_url)
    queue = f"wk-{uuid.uuid4().hex[:10]}"
    yield c, queue
    c.delete(fleet.yade_version_key(queue), *c.keys(fleet.worker_key(queue, "*")))
    c.close()


def test_the_fleet_version_is_the_live_workers_most_common_then_the_last_one_reported(client):
    c, queue = client
    assert fleet.fleet_yade_version(c, queue) is None  # no worker ever reported one

    def beat(name: str, version: str | None) -> None:
        fleet.publish(c, queue=queue, name=name, yade_version=version, ttl_s=60)

    beat("a:1", "2023.02a")
    beat("b:2", "2024.1")
    beat("c:3", "2024.1")
    beat("d:4", None)  # a worker whose launcher gave no version counts for none
    assert fleet.fleet_yade_version(c, queue) == "2024.1"
    assert [(b.name, b.yade_version) for b in fleet.live_workers(c, queue)] == [
        ("a:1", "2023.02a"), ("b:2", "2024.1"), ("c:3", "2024.1"), ("d:4", None)]
    fleet.withdraw(c, queue=queue, name="c:3")
    # a tie goes to the greatest version string, whichever beat last
    beat("a:1", "2023.02a")
    assert fleet.fleet_yade_version(c, queue) == "2024.1"
    for name in ("a:1", "b:2", "d:4"):
        fleet.withdraw(c, queue=queue, name=name)
    # nobody alive: the last version any worker reported, kept without expiry
    assert fleet.live_workers(c, queue) == []
    assert fleet.fleet_yade_version(c, queue) == "2023.02a"
    assert c.ttl(fleet.yade_version_key(queue)) == -1
    # another deployment's queue on the same Redis knows nothing of these workers
    assert fleet.fleet_yade_version(c, f"{queue}-other") is None

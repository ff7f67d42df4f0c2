"""The workers of a deployment as Redis sees them: each worker's beacon and the YADE version it reports.

A worker keeps ``grainlab:worker:<queue>:<name>`` alive (it expires after a few missed beats) with a
JSON record ``{"yade_version": ...}``, and writes the version to ``grainlab:yade_version:<queue>``
without expiry, so the fleet's version is known while no worker runs. The API reads both (health,
and the version a submitted case is hashed with); the workers write them. Deployments sharing one
Redis keep apart by their queue name.
"""

from __future__ import annotations

import collections
import json
import os
import socket
from dataclasses import dataclass

import redis

from .config import get_settings

WORKER_KEY = "grainlab:worker:"
YADE_VERSION_KEY = "grainlab:yade_version:"
BEACON_BEATS = 3  # a beacon outlives this many missed beats, then /api/health drops its worker


def worker_name() -> str:
    """This process's name in beacons and attempts: host and pid."""
    return f"{socket.gethostname()}:{os.getpid()}"


def worker_key(queue: str, name: str) -> str:
    """The beacon a worker of this queue keeps alive: deployments sharing a Redis have their own."""
    return f"{WORKER_KEY}{queue}:{name}"


def yade_version_key(queue: str) -> str:
    """The last YADE version any worker of this queue reported (no expiry)."""
    return f"{YADE_VERSION_KEY}{queue}"


@dataclass(frozen=True)
class WorkerBeacon:
    name: str
    yade_version: str | None
    slots: int = 1


def publish(client: redis.Redis, *, queue: str, name: str, yade_version: str | None, ttl_s: float,
            slots: int = 1) -> None:
    """One beat: renew this worker's beacon (expiring after ``ttl_s``) with the cases it runs at once
    (``slots``), and record its YADE version."""
    record = {"yade_version": yade_version, "slots": slots}
    with client.pipeline(transaction=False) as pipe:
        pipe.set(worker_key(queue, name), json.dumps(record), px=max(1, int(ttl_s * 1000)))
        if yade_version:
            pipe.set(yade_version_key(queue), yade_version)
        pipe.execute()


def withdraw(client: redis.Redis, *, queue: str, name: str) -> None:
    """A stopping worker's beacon goes at once (the recorded version stays)."""
    client.delete(worker_key(queue, name))


def _record(raw: bytes | None) -> dict:
    try:
        record = json.loads(raw) if raw else None
    except ValueError:
        return {}
    return record if isinstance(record, dict) else {}


def _version_of(raw: bytes | None) -> str | None:
    """The version in a beacon's record; None for a record without one (or an older worker's "alive")."""
    version = _record(raw).get("yade_version")
    return version if isinstance(version, str) and version else None


def _slots_of(raw: bytes | None) -> int:
    """The case slots in a beacon's record; 1 for a record without them (an older worker's)."""
    slots = _record(raw).get("slots")
    return slots if isinstance(slots, int) and slots >= 1 else 1


def live_workers(client: redis.Redis, queue: str) -> list[WorkerBeacon]:
    """The workers of ``queue`` whose beacon has not expired, by name."""
    prefix = worker_key(queue, "")
    keys = sorted(client.scan_iter(f"{prefix}*", count=100))
    values = client.mget(keys) if keys else []
    beacons = [WorkerBeacon(key.decode()[len(prefix):], _version_of(value), _slots_of(value))
               for key, value in zip(keys, values) if value is not None]  # None: expired since the scan
    return sorted(beacons, key=lambda b: b.name)


def fleet_slots(client: redis.Redis | None = None, queue: str | None = None) -> int:
    """Cases the live workers of ``queue`` run at once, summed (0 with none live). Raises redis.RedisError
    when Redis does not answer."""
    queue = queue or get_settings().queue
    if client is None:
        with redis.Redis.from_url(get_settings().redis_url, socket_timeout=5, socket_connect_timeout=5) as own:
            return fleet_slots(own, queue)
    return sum(b.slots for b in live_workers(client, queue))


def fleet_yade_version(client: redis.Redis | None = None, queue: str | None = None) -> str | None:
    """The YADE version the live workers of ``queue`` report: the most common, a tie going to the greatest
    version string (the same answer on every call); with no live worker reporting one, the last version
    ever recorded; None when no worker ever reported one.

    Without ``client`` or ``queue`` it asks the configured Redis about the configured queue. A Redis
    that does not answer raises redis.RedisError.
    """
    queue = queue or get_settings().queue
    if client is None:
        with redis.Redis.from_url(get_settings().redis_url, socket_timeout=5, socket_connect_timeout=5) as own:
            return fleet_yade_version(own, queue)
    counts = collections.Counter(b.yade_version for b in live_workers(client, queue) if b.yade_version)
    if counts:
        return max(counts.items(), key=lambda item: (item[1], item[0]))[0]
    last = client.get(yade_version_key(queue))
    return last.decode() if last else None

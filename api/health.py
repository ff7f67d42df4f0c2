"""Is the database up, does the broker answer, is any worker alive (and which YADE does each run)?"""

from __future__ import annotations

import redis
from sqlalchemy import text

from core import fleet
from core.config import get_settings
from storage.db import get_engine

from .schemas import Health, WorkerHealth


def check_health() -> Health:
    settings = get_settings()
    try:
        with get_engine().connect() as conn:
            conn.execute(text("SELECT 1"))
        database = "ok"
    except Exception as exc:  # noqa: BLE001 - any failure means down; say which
        database = f"down: {type(exc).__name__}"
    beacons: list[fleet.WorkerBeacon] = []
    yade_version = None
    client = redis.Redis.from_url(settings.redis_url, socket_timeout=2, socket_connect_timeout=2)
    try:
        client.ping()
        broker = "ok"
        beacons = fleet.live_workers(client, settings.queue)
        yade_version = fleet.fleet_yade_version(client, settings.queue)
    except redis.RedisError as exc:
        broker = f"down: {type(exc).__name__}"
    finally:
        client.close()
    return Health(ok=database == "ok" and broker == "ok" and bool(beacons),
                  database=database, broker=broker, workers=[b.name for b in beacons],
                  worker_details=[WorkerHealth(name=b.name, yade_version=b.yade_version) for b in beacons],
                  yade_version=yade_version)

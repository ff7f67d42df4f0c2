"""Is the database up, does the broker answer, is any worker alive?"""

from __future__ import annotations

import redis
from sqlalchemy import text

from core.config import get_settings
from storage.db import get_engine

from .schemas import Health

WORKER_KEY = "grainlab:worker:"


def worker_key(queue: str, name: str) -> str:
    """The beacon a worker of this queue keeps alive: deployments sharing a Redis have their own."""
    return f"{WORKER_KEY}{queue}:{name}"


def check_health() -> Health:
    settings = get_settings()
    try:
        with get_engine().connect() as conn:
            conn.execute(text("SELECT 1"))
        database = "ok"
    except Exception as exc:  # noqa: BLE001 - any failure means down; say which
        database = f"down: {type(exc).__name__}"
    workers: list[str] = []
    client = redis.Redis.from_url(settings.redis_url, socket_timeout=2, socket_connect_timeout=2)
    try:
        client.ping()
        broker = "ok"
        prefix = worker_key(settings.queue, "")
        workers = sorted(k.decode()[len(prefix):] for k in client.scan_iter(f"{prefix}*", count=100))
    except redis.RedisError as exc:
        broker = f"down: {type(exc).__name__}"
    finally:
        client.close()
    return Health(ok=database == "ok" and broker == "ok" and bool(workers),
                  database=database, broker=broker, workers=workers)

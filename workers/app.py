"""The Celery application, built from the shared settings."""

from __future__ import annotations

import logging
import threading

import redis
from celery import Celery
from celery.signals import worker_process_init, worker_ready, worker_shutdown

from core.config import get_settings

settings = get_settings()

app = Celery("grainlab", broker=settings.redis_url, include=["workers.tasks"])
app.conf.update(
    task_acks_late=True,                 # a message is acknowledged only after its case finished ...
    task_reject_on_worker_lost=True,     # ... and requeued when the worker process dies
    worker_prefetch_multiplier=1,        # a worker holds one case at a time
    task_default_queue=settings.queue,
    task_serializer="json",
    accept_content=["json"],
    task_ignore_result=True,             # results live in storage/, not in the broker
    broker_connection_retry_on_startup=True,
    broker_transport_options={
        "visibility_timeout": int(settings.case_time_limit_s) + 3600,  # longer than the longest case
        "priority_steps": list(range(10)),
        "sep": ":",
        "queue_order_strategy": "priority",
    },
    worker_send_task_events=False,
)


@worker_process_init.connect
def _fresh_connections(**_: object) -> None:
    """A forked pool process opens its own database connections."""
    from storage.db import reset_engine

    reset_engine()


BEACON_BEATS = 3  # a worker's beacon outlives this many missed beats, then /api/health drops it
_stopping = threading.Event()
_beacon_lock = threading.Lock()


def _beacon_key() -> str:
    from api.health import worker_key

    from .execute import worker_name

    return worker_key(settings.queue, worker_name())


@worker_ready.connect
def _start_sweeper(**_: object) -> None:
    """The main worker process beats (its beacon for /api/health) and sweeps every other beat, even while
    its pool runs a long case."""
    from .execute import sweep

    key = _beacon_key()

    def loop() -> None:
        beacon = redis.Redis.from_url(settings.redis_url, socket_timeout=5)
        beats = 0
        while not _stopping.is_set():
            try:
                with _beacon_lock:
                    if _stopping.is_set():
                        break
                    beacon.set(key, "alive", px=int(settings.heartbeat_s * BEACON_BEATS * 1000))
                if beats % 2 == 0:
                    sweep()
            except Exception:  # noqa: BLE001 - a sweep failing must not stop the next one
                logging.getLogger("grainlab.sweeper").exception("sweep failed")
            beats += 1
            _stopping.wait(settings.heartbeat_s)

    threading.Thread(target=loop, name="grainlab-sweeper", daemon=True).start()


@worker_shutdown.connect
def _drop_beacon(**_: object) -> None:
    """A worker that stops leaves /api/health at once, not when its beacon expires."""
    with _beacon_lock:
        _stopping.set()
        client = redis.Redis.from_url(settings.redis_url, socket_timeout=5)
        try:
            client.delete(_beacon_key())
        except redis.RedisError:
            pass
        finally:
            client.close()

"""The Celery application, built from the shared settings."""

from __future__ import annotations

import logging

from celery import Celery
from celery.signals import worker_process_init, worker_ready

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


@worker_ready.connect
def _start_sweeper(**_: object) -> None:
    """The main worker process sweeps every few seconds, even while its pool runs a long case."""
    import threading
    import time

    from .execute import sweep

    import redis

    from api.health import worker_key

    from .execute import worker_name

    name = worker_name()

    def loop() -> None:
        beacon = redis.Redis.from_url(settings.redis_url, socket_timeout=5)
        while True:
            try:
                beacon.set(worker_key(settings.queue, name), "alive", ex=int(settings.heartbeat_s * 6))
                sweep()
            except Exception:  # noqa: BLE001 - a sweep failing must not stop the next one
                logging.getLogger("grainlab.sweeper").exception("sweep failed")
            time.sleep(settings.heartbeat_s * 2)

    threading.Thread(target=loop, name="grainlab-sweeper", daemon=True).start()

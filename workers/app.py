"""The Celery application, built from the shared settings: configuration only.

The tasks (workers/tasks.py) and the worker's lifecycle (workers/lifecycle.py: database
connections of a pool process, beacon, sweeper) are modules the worker imports by name
(``include``); producers enqueue through workers/dispatch.py, by task name.
"""

from __future__ import annotations

from celery import Celery

from core.config import get_settings

settings = get_settings()

app = Celery("grainlab", broker=settings.redis_url, include=["workers.tasks", "workers.lifecycle"])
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

"""Putting work on the queue, always after the database commit (the database is the record).

Every producer (the API, the sweeper, a finished preparation) enqueues here, by task name
(Celery's ``send_task``): nothing that enqueues imports the tasks themselves.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable

import redis
from kombu.exceptions import OperationalError

from core.config import get_settings
from storage import cases as case_store
from storage.db import session_scope

from .app import app

RUN_CASE = "grainlab.run_case"
PREPARE_SPECIMEN = "grainlab.prepare_specimen"
SWEEP = "grainlab.sweep"

log = logging.getLogger("grainlab.dispatch")


def broker_priority(priority: int) -> int:
    """Study priority 0..9 (9 first) to the Redis transport's 0..9 (0 first)."""
    return 9 - max(0, min(9, int(priority)))


def _send(task_name: str, items: Iterable[tuple[object, int]]) -> None:
    """Publish the task ``task_name(arg)`` for each (arg, priority) over one broker connection."""
    with app.producer_or_acquire() as producer:
        for arg, priority in items:
            app.send_task(task_name, (arg,), priority=broker_priority(priority), producer=producer)


def send_cases(items: Iterable[tuple[int, int]]) -> None:
    """Run each (case id, priority)."""
    _send(RUN_CASE, items)


def send_specimen(specimen_id: str, priority: int = 0) -> None:
    """Prepare this specimen (then its waiting cases are sent)."""
    _send(PREPARE_SPECIMEN, [(specimen_id, priority)])


def dispatch_queued(case_ids: set[int] | None = None) -> int:
    """Enqueue queued cases whose specimen is ready, and the preparation of pending specimens."""
    runnable, to_prepare = [], {}
    with session_scope() as session:
        for case_id, priority, specimen_id, specimen_state in case_store.queued_cases(session=session,
                                                                                     case_ids=case_ids):
            if specimen_id is None or specimen_state == "ready":
                runnable.append((case_id, priority))
            elif specimen_state == "pending":
                to_prepare[specimen_id] = max(priority, to_prepare.get(specimen_id, 0))
    _send(PREPARE_SPECIMEN, to_prepare.items())
    send_cases(runnable)
    return len(runnable) + len(to_prepare)


def dispatch_or_defer(case_ids: set[int] | None = None) -> bool:
    """dispatch_queued, but a broker that is down is not the caller's failure: what was committed stays
    queued in the database and the workers' sweeper sends it once the broker is back. False if deferred."""
    try:
        dispatch_queued(case_ids)
        return True
    except (OperationalError, redis.RedisError, OSError) as exc:
        log.warning("broker unavailable, %s case(s) left for the sweeper: %s",
                    len(case_ids) if case_ids else "all", exc)
        return False


def broker_is_idle() -> bool:
    """True when no message waits in any priority level of the queue (so queued cases were lost)."""
    queue = app.conf.task_default_queue
    client = redis.Redis.from_url(get_settings().redis_url, socket_timeout=5)
    try:
        names = [queue] + [f"{queue}:{p}" for p in range(1, 10)]
        return sum(client.llen(name) for name in names) == 0
    except redis.RedisError:
        return False
    finally:
        client.close()

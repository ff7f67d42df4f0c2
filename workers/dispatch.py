"""Putting work on the queue, always after the database commit (the database is the record)."""

from __future__ import annotations

from collections.abc import Iterable

from storage import cases as case_store
from storage.db import session_scope


def broker_priority(priority: int) -> int:
    """Study priority 0..9 (9 first) to the Redis transport's 0..9 (0 first)."""
    return 9 - max(0, min(9, int(priority)))


def _send(task, items: Iterable[tuple[object, int]]) -> None:
    """Publish ``task(arg)`` for each (arg, priority) over one broker connection."""
    from .app import app

    with app.producer_or_acquire() as producer:
        for arg, priority in items:
            task.apply_async((arg,), priority=broker_priority(priority), producer=producer)


def send_cases(items: Iterable[tuple[int, int]]) -> None:
    from .tasks import run_case

    _send(run_case, items)


def send_specimen(specimen_id: str, priority: int = 0) -> None:
    from .tasks import prepare_specimen

    _send(prepare_specimen, [(specimen_id, priority)])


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
    from .tasks import prepare_specimen

    _send(prepare_specimen, to_prepare.items())
    send_cases(runnable)
    return len(runnable) + len(to_prepare)


def dispatch_or_defer(case_ids: set[int] | None = None) -> bool:
    """dispatch_queued, but a broker that is down is not the caller's failure: what was committed stays
    queued in the database and the workers' sweeper sends it once the broker is back. False if deferred."""
    import logging

    import redis
    from kombu.exceptions import OperationalError

    try:
        dispatch_queued(case_ids)
        return True
    except (OperationalError, redis.RedisError, OSError) as exc:
        logging.getLogger("grainlab.dispatch").warning("broker unavailable, %s case(s) left for the sweeper: %s",
                                                       len(case_ids) if case_ids else "all", exc)
        return False


def broker_is_idle() -> bool:
    """True when no message waits in any priority level of the queue (so queued cases were lost)."""
    import redis

    from core.config import get_settings

    from .app import app

    queue = app.conf.task_default_queue
    client = redis.Redis.from_url(get_settings().redis_url, socket_timeout=5)
    try:
        names = [queue] + [f"{queue}:{p}" for p in range(1, 10)]
        return sum(client.llen(name) for name in names) == 0
    except redis.RedisError:
        return False
    finally:
        client.close()

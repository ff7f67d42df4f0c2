"""A worker's lifecycle: at start, a database at another schema revision refused; fresh database
connections in each pool process; in the main process a beat that keeps its beacon (core/fleet.py,
read by /api/health) and sweeps every other beat; at a warm shutdown, the running cases interrupted
and requeued (workers/stopping.py)."""

from __future__ import annotations

import logging
import threading
from concurrent.futures import Future, wait

import redis
from celery.signals import worker_init, worker_process_init, worker_ready, worker_shutdown, worker_shutting_down

from core import fleet
from core.config import get_settings
from storage.db import get_engine, reset_engine
from storage.migrate import SchemaMismatch

from . import stopping
from .execute import worker_yade_version
from .sweeper import sweep

log = logging.getLogger("grainlab.sweeper")
FIRST_BEAT_WAIT_S = 10.0  # how long the first beat waits for the launcher's --version
_stopping = threading.Event()
_beacon_lock = threading.Lock()
_pool: list[object] = []  # the main process's task pool, once it is ready


@worker_init.connect
def _open_database(**_: object) -> None:
    """A worker refuses to start on a database at another schema revision than the code's (the message
    names both, and `make migrate` when the database is behind); one that does not answer yet fails
    its tasks as before."""
    try:
        get_engine().dispose()  # no connection of the main process is inherited by the pool's forks
    except SchemaMismatch as exc:
        log.critical("refusing to start: %s", exc)
        raise SystemExit(f"grainlab worker refusing to start: {exc}") from None  # a signal's Exception is only logged
    except Exception as exc:  # noqa: BLE001 - as before migrations: the tasks meet the error
        log.warning("the database is not available yet: %s", exc)


@worker_process_init.connect
def _fresh_process(**_: object) -> None:
    """A forked pool process opens its own database connections."""
    reset_engine()
    stopping.install_in_pool_process()


@worker_ready.connect
def _start_beat(sender: object = None, **_: object) -> None:
    """The main worker process beats (its beacon, with its YADE version) and sweeps every other beat,
    even while its pool runs a long case."""
    settings = get_settings()
    name = fleet.worker_name()
    version: Future = Future()
    slots = getattr(getattr(sender, "controller", None), "concurrency", None) or 1  # the worker's pool size

    def ask() -> None:
        version.set_result(worker_yade_version())
        log.info("worker %s runs YADE %s (%s)", name, version.result() or "of unknown version",
                 settings.yade_command)

    threading.Thread(target=ask, name="grainlab-yade-version", daemon=True).start()

    def loop() -> None:
        client = redis.Redis.from_url(settings.redis_url, socket_timeout=5)
        # the first beacon carries the version (a healthy stack hashes its first study with it) unless
        # the launcher is slow to answer
        wait([version], timeout=FIRST_BEAT_WAIT_S)
        beats = 0
        while not _stopping.is_set():
            try:
                with _beacon_lock:
                    if _stopping.is_set():
                        break
                    # until the launcher has answered, the beacon says no version
                    fleet.publish(client, queue=settings.queue, name=name,
                                  yade_version=version.result() if version.done() else None,
                                  ttl_s=settings.heartbeat_s * fleet.BEACON_BEATS, slots=int(slots))
                if beats % 2 == 0:
                    sweep()
            except Exception:  # noqa: BLE001 - a sweep failing must not stop the next one
                log.exception("sweep failed")
            beats += 1
            _stopping.wait(settings.heartbeat_s)

    threading.Thread(target=loop, name="grainlab-sweeper", daemon=True).start()


@worker_ready.connect
def _keep_pool(sender: object, **_: object) -> None:
    _pool[:] = [getattr(sender, "pool", None)]  # the consumer's pool: its processes are told of a stop


@worker_shutting_down.connect
def _interrupt_running(**_: object) -> None:
    """Celery's warm shutdown waits for running tasks: ask them to stop now and requeue their work."""
    try:
        pids = (_pool[0].info or {}).get("processes", []) if _pool and _pool[0] is not None else []
    except Exception:  # noqa: BLE001 - a pool without process info (solo, threads) runs tasks here
        pids = []
    stopping.relay(pids)


@worker_shutdown.connect
def _drop_beacon(**_: object) -> None:
    """A worker that stops leaves /api/health at once, not when its beacon expires."""
    settings = get_settings()
    with _beacon_lock:
        _stopping.set()
        client = redis.Redis.from_url(settings.redis_url, socket_timeout=5)
        try:
            fleet.withdraw(client, queue=settings.queue, name=fleet.worker_name())
        except redis.RedisError:
            pass
        finally:
            client.close()

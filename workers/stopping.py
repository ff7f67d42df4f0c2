"""A worker's stop that loses nothing: a SIGTERM interrupts the case or preparation a pool process
runs, which closes its attempt as ``interrupted`` and puts its Celery message back on the queue.

Two ways reach a pool process. Celery's warm shutdown (SIGTERM or SIGINT to the main process: `make
down`, `docker compose stop`) waits for running tasks and tells them nothing, so the main process
relays ``RELAY_SIGNAL`` to its pool processes (workers/lifecycle.py). A SIGTERM to the whole process
group (systemd, Slurm, a terminal's ``kill -- -PGID``) reaches each pool process itself.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

from celery.exceptions import Reject

RELAY_SIGNAL = signal.SIGUSR2  # unused by Celery's pool processes (SIGUSR1 is theirs)
log = logging.getLogger("grainlab.worker")
_requested = threading.Event()
_busy = threading.Event()  # this process runs a case or a preparation


class Interrupted(Exception):
    """The work stopped because the worker is stopping; its message goes back to the queue."""


def requested() -> bool:
    """Whether this process was asked to stop the work it runs."""
    return _requested.is_set()


def request() -> None:
    _requested.set()


def _on_sigterm(signum: int, frame: object) -> None:
    if _busy.is_set() and not _requested.is_set():
        _requested.set()  # the running child is stopped at its next tick (workers/child.py)
        return
    # idle, or told a second time: end now, as a pool process does without this handler
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


def _on_relay(signum: int, frame: object) -> None:
    _requested.set()  # idle too: a task handed over meanwhile goes back at once


def install_in_pool_process() -> None:
    """Handle SIGTERM and the main process's relay in a freshly forked pool process."""
    _requested.clear()
    signal.signal(signal.SIGTERM, _on_sigterm)
    signal.signal(RELAY_SIGNAL, _on_relay)


def relay(pids: Iterable[int]) -> None:
    """From the main process at its warm shutdown: ask each pool process to stop its work."""
    request()  # a pool that runs tasks in the main process (solo) sees it here
    for pid in pids:
        try:
            os.kill(pid, RELAY_SIGNAL)
        except (ProcessLookupError, PermissionError):
            continue


@contextmanager
def guard(what: str) -> Iterator[None]:
    """Run a task's work so that a stop requeues its message (Celery's ``Reject(requeue=True)``):
    before it starts, or once it has closed its attempt after ``Interrupted``."""
    if requested():
        log.info("%s: not started, the worker is stopping; back to the queue", what)
        raise Reject("the worker is stopping", requeue=True)
    _busy.set()
    try:
        yield
    except Interrupted as exc:
        log.info("%s: interrupted by the worker's stop; back to the queue", what)
        raise Reject(str(exc), requeue=True) from exc
    finally:
        _busy.clear()

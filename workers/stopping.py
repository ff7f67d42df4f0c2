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
_terms = 0  # SIGTERMs this pool process received
_in_pool = False  # a pool process (in the main process SIGTERM is Celery's warm shutdown)
_previous: list[object] = [signal.SIG_DFL]  # the SIGTERM handler ours stands in front of (billiard's)
LINGER_S = 2.0  # a pool process told to end by SIGTERM ends this long after its interrupted task


class Interrupted(Exception):
    """The work stopped because the worker is stopping; its message goes back to the queue."""


def requested() -> bool:
    """Whether this process was asked to stop the work it runs."""
    return _requested.is_set()


def request() -> None:
    _requested.set()


def _on_sigterm(signum: int, frame: object) -> None:
    global _terms
    _terms += 1  # counted apart from the relay: a group's SIGTERM and the relay arrive together
    if _busy.is_set() and _terms == 1:
        _requested.set()  # the running child is stopped at its next tick (workers/child.py)
        return
    _end_now(signum, frame)  # idle, or told a second time: end now, as without this handler


def _end_now(signum: int, frame: object) -> None:
    previous = _previous[0]
    signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
    if callable(previous):
        previous(signum, frame)  # billiard's: exits through the finally blocks
    else:
        os.kill(os.getpid(), signal.SIGTERM)


def _handle_sigterm() -> None:
    """Put our SIGTERM handler in front of billiard's, which it installs after worker_process_init."""
    current = signal.getsignal(signal.SIGTERM)
    if current is not _on_sigterm:
        _previous[0] = current
        signal.signal(signal.SIGTERM, _on_sigterm)


def _on_relay(signum: int, frame: object) -> None:
    _requested.set()  # idle too: a task handed over meanwhile goes back at once


def install_in_pool_process() -> None:
    """Handle the main process's relay in a freshly forked pool process (SIGTERM: ``guard``)."""
    global _terms, _in_pool
    _requested.clear()
    _terms, _in_pool = 0, True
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
    if _terms:  # this pool process was told to end: it does before taking more work, and Celery
        _end_now(signal.SIGTERM, None)  # requeues the message of a process lost (task_reject_on_worker_lost)
    if requested():
        log.info("%s: not started, the worker is stopping; back to the queue", what)
        raise Reject("the worker is stopping", requeue=True)
    if _in_pool:
        _handle_sigterm()
    _busy.set()
    try:
        yield
    except Interrupted as exc:
        log.info("%s: interrupted by the worker's stop; back to the queue", what)
        raise Reject(str(exc), requeue=True) from exc
    finally:
        _busy.clear()
        if _terms:  # told to end: so it does once the task's answer is sent, as without our handler
            signal.signal(signal.SIGTERM, _end_now)
            threading.Timer(LINGER_S, os.kill, (os.getpid(), signal.SIGTERM)).start()

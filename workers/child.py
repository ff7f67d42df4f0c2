"""Run one YADE child process: stream its log, report progress, stop it on cancel, time limit or a
worker's stop (the last two at a checkpoint, when the child keeps them)."""

from __future__ import annotations

import collections
import ctypes
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from simulations.runner import EXIT_STOPPED, parse_progress

TAIL_LINES = 40
# how long a child asked to stop (a worker's stop, a time limit) has to write its checkpoint and exit:
# within `make down`'s and compose's 25 s, with time left for the attempt's bookkeeping
STOP_GRACE_S = 15.0


@dataclass
class ChildOutcome:
    returncode: int | None
    tail: str
    cancelled: bool = False
    timed_out: bool = False
    interrupted: bool = False  # stopped because the worker is stopping (workers/stopping.py)
    checkpointed: bool = False  # asked to stop, the child wrote a checkpoint and exited (EXIT_STOPPED)
    wall_s: float = 0.0
    progress: dict[str, Any] = field(default_factory=dict)  # the child's last progress record

    @property
    def ok(self) -> bool:
        return self.returncode == 0 and not self.cancelled and not self.timed_out and not self.interrupted

    def reason(self) -> str:
        how = "at a checkpoint" if self.checkpointed else "without a checkpoint"
        if self.interrupted:
            return f"interrupted by the worker's stop after {self.wall_s:.0f} s, {how}"
        if self.cancelled:
            return "cancelled by request"
        if self.timed_out:
            return f"stopped at the time limit after {self.wall_s:.0f} s, {how}"
        last = [line for line in self.tail.splitlines() if line.strip()][-12:]
        return f"YADE exited with code {self.returncode}: " + "\n".join(last)


def run_child(argv: list[str], *, env: dict[str, str], log_path: Path, time_limit_s: float,
              on_tick: Callable[[dict[str, Any] | None], bool], tick_s: float = 1.0,
              interrupted: Callable[[], bool] = lambda: False,
              request_stop: Callable[[], None] | None = None) -> ChildOutcome:
    """Run ``argv`` in its own process group.

    ``on_tick(latest_progress)`` is called about every ``tick_s``; it returns
    False to stop the child (a cancel: killed). ``interrupted()`` true (the worker is
    stopping) or ``time_limit_s`` reached ends it through ``stop_at_checkpoint``.
    ``request_stop()`` asks the child to checkpoint and exit (runner.request_stop).
    """
    tail: collections.deque[str] = collections.deque(maxlen=TAIL_LINES)
    latest: dict[str, Any] = {}
    lock = threading.Lock()
    start = time.monotonic()
    with open(log_path, "a", buffering=1) as log:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=env, text=True, errors="replace", start_new_session=True,
                                preexec_fn=_die_with_parent)

        def pump() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                log.write(line)
                record = parse_progress(line)
                with lock:
                    if record is not None:
                        latest.clear()
                        latest.update(record)
                    else:
                        tail.append(line.rstrip("\n"))

        def beat() -> None:
            """A tick while the child writes its checkpoint: the attempt keeps beating meanwhile."""
            with lock:
                snapshot = dict(latest) if latest else None
            on_tick(snapshot)

        reader = threading.Thread(target=pump, daemon=True)
        reader.start()
        outcome = ChildOutcome(returncode=None, tail="")
        try:
            while True:
                try:
                    proc.wait(timeout=tick_s)
                    break
                except subprocess.TimeoutExpired:
                    pass
                if interrupted():
                    outcome.interrupted = True
                    outcome.checkpointed = stop_at_checkpoint(proc, request_stop, beat=beat)
                    break
                with lock:
                    snapshot = dict(latest) if latest else None
                if not on_tick(snapshot):
                    outcome.cancelled = True
                    break
                if time.monotonic() - start > time_limit_s:
                    outcome.timed_out = True
                    outcome.checkpointed = stop_at_checkpoint(proc, request_stop, beat=beat)
                    break
        finally:
            if proc.poll() is None:
                _kill_group(proc)
            reader.join(timeout=5)
    outcome.returncode = proc.returncode
    if proc.returncode == 0:  # it finished its case while it was being stopped: the result stands
        outcome.interrupted = outcome.timed_out = False
    outcome.wall_s = time.monotonic() - start
    with lock:
        outcome.tail = "\n".join(tail)
        outcome.progress = dict(latest)
    return outcome


def stop_at_checkpoint(proc: subprocess.Popen, request_stop: Callable[[], None] | None,
                       grace_s: float = STOP_GRACE_S, beat: Callable[[], None] | None = None,
                       tick_s: float = 1.0) -> bool:
    """Ask the child to write a checkpoint and exit, wait ``grace_s`` for it, then kill what is left.
    ``beat()`` is called every ``tick_s`` meanwhile, so that the grace is not taken for a silence.
    Whether it exited at a checkpoint (EXIT_STOPPED). Without ``request_stop`` it is killed at once."""
    if request_stop is not None:
        try:
            request_stop()
            deadline = time.monotonic() + grace_s
            while proc.poll() is None and time.monotonic() < deadline:
                try:
                    proc.wait(timeout=min(tick_s, max(0.0, deadline - time.monotonic())))
                except subprocess.TimeoutExpired:
                    if beat is not None:
                        beat()
        except OSError:
            pass
    if proc.poll() is None:
        _kill_group(proc)
    return proc.returncode == EXIT_STOPPED


def _kill_group(proc: subprocess.Popen, grace_s: float = 2.0) -> None:
    """SIGTERM the child's whole process group, then SIGKILL what is left."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=grace_s)
            return
        except subprocess.TimeoutExpired:
            continue


def _die_with_parent() -> None:
    """In the child before exec: get SIGKILL when the worker process dies (Linux prctl)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass

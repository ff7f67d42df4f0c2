"""Run one YADE child process: stream its log, report progress, stop it on cancel, time limit or a
worker's stop."""

from __future__ import annotations

import collections
import ctypes
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from simulations.runner import parse_progress

TAIL_LINES = 40


@dataclass
class ChildOutcome:
    returncode: int | None
    tail: str
    cancelled: bool = False
    timed_out: bool = False
    interrupted: bool = False  # stopped because the worker is stopping (workers/stopping.py)
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.returncode == 0 and not self.cancelled and not self.timed_out and not self.interrupted

    def reason(self) -> str:
        if self.interrupted:
            return f"interrupted by the worker's stop after {self.wall_s:.0f} s"
        if self.cancelled:
            return "cancelled by request"
        if self.timed_out:
            return f"killed at the time limit after {self.wall_s:.0f} s"
        last = [line for line in self.tail.splitlines() if line.strip()][-12:]
        return f"YADE exited with code {self.returncode}: " + "\n".join(last)


def run_child(argv: list[str], *, env: dict[str, str], log_path: Path, time_limit_s: float,
              on_tick: Callable[[dict[str, Any] | None], bool], tick_s: float = 1.0,
              interrupted: Callable[[], bool] = lambda: False) -> ChildOutcome:
    """Run ``argv`` in its own process group.

    ``on_tick(latest_progress)`` is called about every ``tick_s``; it returns
    False to stop the child (a cancel). The child is killed at ``time_limit_s``.
    ``interrupted()`` true (the worker is stopping) ends it through ``stop_interrupted``.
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
                    stop_interrupted(proc)
                    break
                with lock:
                    snapshot = dict(latest) if latest else None
                if not on_tick(snapshot):
                    outcome.cancelled = True
                    break
                if time.monotonic() - start > time_limit_s:
                    outcome.timed_out = True
                    break
        finally:
            if proc.poll() is None:
                _kill_group(proc)
            reader.join(timeout=5)
    outcome.returncode = proc.returncode
    outcome.wall_s = time.monotonic() - start
    with lock:
        outcome.tail = "\n".join(tail)
    return outcome


def stop_interrupted(proc: subprocess.Popen) -> None:
    """How a worker's stop ends a running child, within the stop's grace (`make down` allows 30 s).

    The hook for checkpoints (issue 29): a child that can save its state is to be asked here to
    write its checkpoint and exit. Until then it is stopped as a cancel stops it.
    """
    _kill_group(proc)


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

"""A case's child run by hand and SIGKILLed once it has checkpointed far enough, as a worker that
dies leaves it: the checkpoint tests' and benchmarks' way of interrupting a run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

from simulations.base import CaseKind
from simulations.runner import child_env, command, request_stop


def newest_fraction(ck: Path) -> float:
    """The case's fraction at the newest whole checkpoint in ``ck`` (-1 if none)."""
    try:
        for folder in sorted(ck.iterdir(), reverse=True):
            if (folder / "manifest.json").exists():
                return json.loads((folder / "state.json").read_text())["fraction"]
    except (OSError, ValueError):   # the child is writing or pruning a folder: look again
        pass
    return -1.0


def run_child(kind: CaseKind, job: Path, kill_at: float | None = None,
              timeout_s: float = 600) -> tuple[int, str]:
    """The child of ``job`` to its end, or SIGKILLed as soon as it has written a checkpoint at
    ``kill_at`` of the case or beyond. Its exit code (-SIGKILL when killed) and its stderr."""
    proc = subprocess.Popen(command(kind=kind, job_path=job), env=child_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    if kill_at is not None:
        ck = Path(json.loads(job.read_text())["checkpoint_dir"])
        while proc.poll() is None and newest_fraction(ck) < kill_at:
            time.sleep(0.005)
        if proc.poll() is None:   # else it ended first: its exit code says so
            os.kill(proc.pid, signal.SIGKILL)
    err = proc.communicate(timeout=timeout_s)[1]
    return proc.returncode, err


def stop_once_checkpointed(kind: CaseKind, job: Path, at: float = 0.0, after_s: float = 0.0,
                           timeout_s: float = 300) -> tuple[int, str, str]:
    """The child of ``job`` asked to stop (runner.request_stop, as a worker's stop asks it) ``after_s``
    after it has written a checkpoint at ``at`` of the case or beyond. Its exit code, stdout, stderr."""
    proc = subprocess.Popen(command(kind=kind, job_path=job), env=child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    ck = Path(json.loads(job.read_text())["checkpoint_dir"])
    while proc.poll() is None and newest_fraction(ck) < at:
        time.sleep(0.005)
    time.sleep(after_s)
    request_stop(job.parent)
    out, err = proc.communicate(timeout=timeout_s)
    return proc.returncode, out, err

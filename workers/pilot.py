"""A pilot worker: what one Slurm job of ``grainlab workers slurm`` runs (workers/slurm.py).

    python -m workers.pilot --concurrency C

It starts a Celery worker of the deployment's queue and stops it, as ``make down`` does (SIGTERM: a
warm shutdown), at ``GRAINLAB_WORKER_ENDS_AT``: the job's walltime less the drain its script was
written with. A running case is then stopped at a checkpoint and put back on the queue for the next
job. Until then the worker takes no case it is not expected to finish (workers/execute.py,
``_leave_if_no_time``), and stops by itself when it meets one.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

from core.config import get_settings

STOP_WAIT_S = 120.0  # after its SIGTERM, how long the worker may take to checkpoint its case and exit


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m workers.pilot", description=__doc__.splitlines()[0])
    parser.add_argument("--concurrency", type=int, default=1, help="cases at once (the job's CPUs)")
    args = parser.parse_args(argv)
    settings = get_settings()
    job = "_".join(filter(None, (os.environ.get("SLURM_ARRAY_JOB_ID") or os.environ.get("SLURM_JOB_ID"),
                                 os.environ.get("SLURM_ARRAY_TASK_ID"))))
    worker = subprocess.Popen([sys.executable, "-m", "celery", "-A", "workers.app", "worker", "--loglevel=INFO",
                               f"--concurrency={args.concurrency}", "--prefetch-multiplier=1", "-Q", settings.queue,
                               "--hostname", f"slurm-{job or os.getpid()}@%h", "--without-gossip",
                               "--without-mingle"])

    def stop(*_: object) -> None:
        if worker.poll() is None:
            worker.send_signal(signal.SIGTERM)

    signal.signal(signal.SIGTERM, stop)  # Slurm's own signal at the walltime, or scancel's
    signal.signal(signal.SIGINT, stop)
    ends_at = settings.worker_ends_at
    while worker.poll() is None:
        if ends_at and time.time() >= ends_at:
            print(f"pilot {job}: the job's end is near; stopping the worker", flush=True)
            stop()
            try:
                worker.wait(timeout=STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                worker.kill()
            break
        time.sleep(1.0)
    return worker.wait()


if __name__ == "__main__":
    sys.exit(main())

"""Pilot workers as Slurm jobs: ``grainlab workers slurm`` writes an sbatch script the user can read and
edit, and submits it (docs/cluster.md, "Slurm").

Each array task of the script runs ``python -m workers.pilot``: a Celery worker of the deployment's
queue that takes cases while its job's remaining walltime exceeds the expected duration of the next
one, and is stopped ``drain`` seconds before the walltime ends, its running case left at a checkpoint
for another job to resume.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_TIME = re.compile(r"^(?:(\d+)-)?(\d{1,2}):(\d{2}):(\d{2})$")
# what a worker needs of the deployment: every GRAINLAB_ setting in the submitting shell goes to the job
_PASSED_ON = re.compile(r"^GRAINLAB_[A-Z0-9_]+$")
_NOT_PASSED_ON = {"GRAINLAB_API_TOKEN", "GRAINLAB_READ_TOKEN", "GRAINLAB_URL"}  # the API's, not a worker's


class SlurmError(Exception):
    """sbatch refused the script (its message), or it could not be run."""


@dataclass(frozen=True)
class Pilots:
    jobs: int                   # array tasks
    time: str                   # walltime per job, [D-]HH:MM:SS
    cpus_per_job: int = 1       # CPUs per job: one case per GRAINLAB_YADE_THREADS of them
    partition: str | None = None
    drain_s: float = 300.0      # the worker is stopped this long before the walltime ends
    at_once: int | None = None  # array tasks running at once (sbatch's %N); None: as many as fit

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise ValueError(f"--jobs must be at least 1, got {self.jobs}")
        if self.cpus_per_job < 1:
            raise ValueError(f"--cpus-per-job must be at least 1, got {self.cpus_per_job}")
        if self.at_once is not None and self.at_once < 1:
            raise ValueError(f"--at-once must be at least 1, got {self.at_once}")
        if not 0 <= self.drain_s < self.walltime_s:
            raise ValueError(f"--drain-s must be in [0, {self.walltime_s:g}) s (the walltime), got {self.drain_s:g}")

    @property
    def walltime_s(self) -> int:
        return walltime_s(self.time)


def walltime_s(text: str) -> int:
    """Seconds of a walltime written [D-]HH:MM:SS (sbatch's --time); ValueError naming the form otherwise."""
    match = _TIME.match(text)
    if not match or int(match[3]) > 59 or int(match[4]) > 59:
        raise ValueError(f"--time must be [D-]HH:MM:SS, e.g. 01:30:00, got {text!r}")
    days, hours, minutes, seconds = (int(g or 0) for g in match.groups())
    total = ((days * 24 + hours) * 60 + minutes) * 60 + seconds
    if total < 60:
        raise ValueError(f"--time must be at least 00:01:00 (Slurm counts whole minutes), got {text!r}")
    return total


def script(pilots: Pilots, log_dir: Path, env: dict[str, str] | None = None) -> str:
    """The sbatch script: its #SBATCH lines, the deployment's settings, and the pilot's command."""
    env = dict(os.environ if env is None else env)
    # one case per GRAINLAB_YADE_THREADS CPUs of the job
    slots = max(1, pilots.cpus_per_job // max(1, int(env.get("GRAINLAB_YADE_THREADS") or 1)))
    array = f"1-{pilots.jobs}" + (f"%{pilots.at_once}" if pilots.at_once else "")
    lines = ["#!/bin/bash",
             "# grainlab pilot workers (workers/slurm.py); edit freely and submit with sbatch.",
             "#SBATCH --job-name=grainlab-worker",
             f"#SBATCH --array={array}",
             f"#SBATCH --time={pilots.time}",
             "#SBATCH --nodes=1",
             "#SBATCH --ntasks=1",
             f"#SBATCH --cpus-per-task={pilots.cpus_per_job}",
             f"#SBATCH --output={log_dir}/worker-%A_%a.log"]
    if pilots.partition:
        lines.append(f"#SBATCH --partition={pilots.partition}")
    lines += ["", "# the deployment's settings, as in the shell that wrote this script"]
    lines += [f"export {k}={shlex.quote(v)}" for k, v in sorted(env.items())
              if _PASSED_ON.match(k) and k not in _NOT_PASSED_ON]
    if "SLURM_CONF" in env:
        lines.append(f"export SLURM_CONF={shlex.quote(env['SLURM_CONF'])}")
    lines += ["# the job's end by the node's clock, less the drain: the pilot stops its worker then",
              f'export GRAINLAB_WORKER_ENDS_AT=$(( $(date +%s) + {pilots.walltime_s} - {int(pilots.drain_s)} ))',
              f"cd {shlex.quote(str(ROOT))}",
              f"exec {shlex.quote(sys.executable)} -m workers.pilot --concurrency {slots}", ""]
    return "\n".join(lines)


def submit(pilots: Pilots, folder: Path, env: dict[str, str] | None = None,
           dry_run: bool = False) -> tuple[Path, str | None]:
    """Write the script into ``folder`` (its jobs' logs beside it) and submit it unless ``dry_run``.
    Returns the script's path and the job id sbatch gave; SlurmError with sbatch's message if refused."""
    folder.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    path = folder / f"grainlab-workers-{stamp}.sbatch"
    path.touch(mode=0o600)  # it holds the deployment's settings, the database's address among them
    path.write_text(script(pilots, folder, env))
    if dry_run:
        return path, None
    try:
        done = subprocess.run(["sbatch", "--parsable", str(path)], capture_output=True, text=True, timeout=60,
                              env=dict(os.environ if env is None else env))
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SlurmError(f"could not run sbatch: {exc}") from None
    if done.returncode != 0:
        raise SlurmError((done.stderr or done.stdout).strip() or f"sbatch exited with {done.returncode}")
    return path, done.stdout.strip().split(";")[0]

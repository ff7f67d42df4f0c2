"""How a YADE child is invoked and how it talks back (a job file in, progress lines and arrays out).

The child reads ``job.json`` (parameters come only through this data file, never
through a command line, code or its environment) and writes ``result.npz`` +
``result.json`` (or ``specimen.json`` when preparing) into its output folder. This module
is the service's only reader and writer of those files: the worker, the benchmarks and the
tests go through write_job, parse_progress, read_result and read_record. The child's side
of the protocol is simulations/scripts/yade_job.py.
"""

from __future__ import annotations

import ctypes.util
import functools
import json
import logging
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel

from .base import CaseKind

PROGRESS_PREFIX = "GRAINLAB_PROGRESS "
JOB_FILE = "job.json"
RESULT_ARRAYS, RESULT_META = "result.npz", "result.json"  # a run's arrays and its scalars, warnings, version
SPECIMEN_META = "specimen.json"  # what a preparation says of the specimen or layer it wrote
# a file the service writes into a running child's output folder: save a checkpoint at the next
# point that can have one and exit with EXIT_STOPPED (simulations/scripts/yade_checkpoint.py)
STOP_REQUEST = "stop-requested"
EXIT_STOPPED = 75


# wall time between two checkpoints of a running case (simulations/TRIAXIAL.md, "Checkpoints")
CHECKPOINT_INTERVAL_S = 300.0
# the most of a run's wall time its checkpoints may take: a slow save stretches the interval
CHECKPOINT_MAX_SHARE = 0.025


def request_stop(output_dir: Path) -> None:
    """Ask the child running in ``output_dir`` to checkpoint and exit (EXIT_STOPPED); a child that
    keeps no checkpoints goes on until it is killed."""
    (output_dir / STOP_REQUEST).touch()


def write_job(*, kind: CaseKind, params: BaseModel | dict[str, Any], mode: str, specimen_path: Path,
              output_dir: Path, threads: int = 1, checkpoint_dir: Path | None = None,
              checkpoint_interval_s: float = CHECKPOINT_INTERVAL_S,
              checkpoint_max_share: float = CHECKPOINT_MAX_SHARE, checkpoint_keep: bool = False) -> Path:
    """Write the child's job file into ``output_dir`` and return its path.

    It carries every parameter of the kind's model, validated (a dict is validated here, so
    parameters stored before one was added get its default), and what the service owns that
    the child needs: the key of the specimen the case starts from and the parameters it
    depends on. The scripts read nothing else that can change a figure and hold no defaults.

    checkpoint_dir (None: no checkpoints), checkpoint_interval_s and checkpoint_max_share (a save
    taking longer than that share of the interval stretches it: 1 for no bound)
    are where and how often (wall time) a run saves its state to resume from; the kind's
    physics_version goes along so a checkpoint of another physics is never resumed. Both are
    execution settings, not parameters: writing a checkpoint does not move a figure
    (simulations/TRIAXIAL.md, "Checkpoints"). checkpoint_keep: the run leaves its checkpoints when it
    ends with a result, for the caller to remove once it has stored it (a worker does: a cut-off
    attempt's child must not remove what its replacement resumes from, docs/cluster.md); else the
    run removes them itself.
    """
    if mode not in ("prepare", "run"):
        raise ValueError(f"mode must be prepare or run, not {mode!r}")
    model = params if isinstance(params, BaseModel) else kind.validate(params)
    job = {"kind": kind.name, "params": model.model_dump(mode="json"), "mode": mode,
           "specimen_path": str(specimen_path), "output_dir": str(output_dir),
           "specimen_key": kind.specimen_key(model), "specimen_fields": list(kind.specimen_fields),
           "threads": int(threads),  # command()'s -j: the child checks the two agree
           "checkpoint_dir": "" if checkpoint_dir is None else str(checkpoint_dir),
           "checkpoint_interval_s": float(checkpoint_interval_s), "checkpoint_max_share": float(checkpoint_max_share),
           "checkpoint_keep": bool(checkpoint_keep), "physics_version": kind.physics_version}
    if not job["checkpoint_interval_s"] > 0:
        raise ValueError(f"checkpoint_interval_s must be > 0, not {checkpoint_interval_s!r}")
    if not 0 < job["checkpoint_max_share"] <= 1:
        raise ValueError(f"checkpoint_max_share must be in (0, 1], not {checkpoint_max_share!r}")
    output_dir.mkdir(parents=True, exist_ok=True)
    path = output_dir / JOB_FILE
    path.write_text(json.dumps(job, indent=1))
    return path


QUIET_LAUNCH = Path(__file__).resolve().parent / "scripts" / "quiet_launch.py"


def command(*, kind: CaseKind, job_path: Path, threads: int = 1, launcher: str = "yade") -> list[str]:
    """argv of the child: YADE's launcher, headless, exiting when the script ends.

    A launcher written in Python (Debian's is) runs through scripts/quiet_launch.py under its own
    interpreter, so that it never opens its XMLRPC server and Python prompt; any other launcher
    runs as it is, servers and all (workers.execute.isolation_prefix still hides them where it can).
    """
    yade_argv = ["-n", "-j", str(int(threads)), "-x", str(kind.script_path), str(job_path)]
    found = launcher_interpreter(launcher)
    if found is None:
        return [launcher, *yade_argv]
    interpreter, path = found
    return [*interpreter, str(QUIET_LAUNCH), path, *yade_argv]


@functools.lru_cache(maxsize=None)
def launcher_interpreter(launcher: str) -> tuple[tuple[str, ...], str] | None:
    """The interpreter named on the ``#!`` line of ``launcher`` (as a command: ``/usr/bin/python3.11``,
    or ``/usr/bin/env python3``) and the launcher's full path, when that line names a Python; else None."""
    path = shutil.which(launcher)
    if path is None:
        return None
    try:
        with open(path, "rb") as f:
            first = f.readline(256).decode("utf-8", "replace")
    except OSError:
        return None
    words = first[2:].split() if first.startswith("#!") else []
    if not words or "python" not in os.path.basename(words[-1] if words[0].endswith("/env") else words[0]):
        return None
    return tuple(words), path


@functools.lru_cache(maxsize=None)
def allocator_library(allocator: str) -> str | None:
    """The library to preload into the child for `allocator`, or None for glibc's malloc.

    YADE allocates every body's state and every contact's geometry and physics one by one;
    jemalloc packs objects of one size together, so the contact loop and the integrator read
    them with fewer cache misses (bench/README.md, "The children's allocator"). Without
    libjemalloc2 installed the child keeps glibc's malloc: slower, the same figures.
    """
    if allocator == "system":
        return None
    if allocator != "jemalloc":
        raise ValueError(f"allocator must be jemalloc or system, not {allocator!r}")
    library = ctypes.util.find_library("jemalloc")
    if library is None:
        logging.getLogger("grainlab").warning("libjemalloc2 is not installed: the YADE children run on "
                                              "glibc's malloc (slower, the same figures)")
    return library


# The service's secrets stay out of YADE: its Python prompt is reachable where no network namespace is
SECRETS = ("GRAINLAB_API_TOKEN", "GRAINLAB_READ_TOKEN", "GRAINLAB_DATABASE_URL", "GRAINLAB_REDIS_URL")


def child_env(threads: int = 1, allocator: str = "jemalloc") -> dict[str, str]:
    """The child runs under Debian's Python: drop the service's virtual environment from its env.
    `allocator`: the child's malloc (allocator_library)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", *SECRETS)}
    library = allocator_library(allocator)
    if library:
        env["LD_PRELOAD"] = " ".join(filter(None, (library, env.get("LD_PRELOAD"))))
    venv = os.environ.get("VIRTUAL_ENV")
    if venv:
        env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                      if not p.startswith(venv))
    env["OMP_NUM_THREADS"] = str(int(threads))
    env.setdefault("PATH", "/usr/local/bin:/usr/bin:/bin")
    return env


def parse_progress(line: str) -> dict[str, Any] | None:
    """The progress record in a child's output line, or None."""
    if not line.startswith(PROGRESS_PREFIX):
        return None
    try:
        record = json.loads(line[len(PROGRESS_PREFIX):])
    except ValueError:
        return None
    return record if isinstance(record, dict) else None


def read_result(out_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The arrays (result.npz) and the record (result.json) a run's child left in ``out_dir``.
    OSError when one is missing, ValueError when one is not what the child writes."""
    with np.load(out_dir / RESULT_ARRAYS) as npz:
        arrays = {name: npz[name] for name in npz.files}
    meta = json.loads((out_dir / RESULT_META).read_text())
    if not isinstance(meta, dict):
        raise ValueError(f"{RESULT_META} holds {type(meta).__name__}, not an object")
    return arrays, meta


def read_record(out_dir: Path, mode: str) -> dict[str, Any]:
    """The JSON record a child of ``mode`` left in ``out_dir`` (result.json of a run, specimen.json of a
    preparation); {} when it wrote none, or none readable."""
    try:
        record = json.loads((out_dir / (RESULT_META if mode == "run" else SPECIMEN_META)).read_text())
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def read_specimen_info(out_dir: Path) -> dict[str, Any]:
    """What a preparation's child said of its specimen (specimen.json); {} when it wrote nothing readable."""
    return read_record(out_dir, "prepare")


_VERSION_LINE = re.compile(r"^Yade version:\s*(\S+)", re.MULTILINE)


@functools.lru_cache(maxsize=None)
def launcher_yade_version(launcher: str = "yade", override: str = "") -> str | None:
    """The YADE version of ``launcher`` as its children report it (``yade.config.version``), asked once
    per launcher from ``yade --version`` (Debian's prints ``Yade version: 2023.02a``). ``override``,
    when set, is returned instead (the GRAINLAB_YADE_VERSION setting). None when the launcher does not
    answer with a version."""
    if override:
        return override
    try:
        proc = subprocess.run([launcher, "--version"], capture_output=True, text=True, timeout=60,
                              stdin=subprocess.DEVNULL, env=child_env(1, "system"))
    except (OSError, subprocess.SubprocessError) as exc:
        logging.getLogger("grainlab").warning("cannot ask %s for its YADE version: %s", launcher, exc)
        return None
    found = _VERSION_LINE.search(proc.stdout + "\n" + proc.stderr)
    if found is None:
        logging.getLogger("grainlab").warning("%s --version printed no YADE version (exit code %s)",
                                              launcher, proc.returncode)
        return None
    return found.group(1)

"""How a YADE child is invoked and how it talks back (a job file in, progress lines and arrays out).

The child reads ``job.json`` (parameters come only through this data file, never
through a command line, code or its environment) and writes ``result.npz`` +
``result.json`` (or ``specimen.json`` when preparing) into its output folder. The
child's side of this protocol is simulations/scripts/yade_job.py.
"""

from __future__ import annotations

import ctypes.util
import functools
import json
import logging
import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from .base import CaseKind

PROGRESS_PREFIX = "GRAINLAB_PROGRESS "


def write_job(*, kind: CaseKind, params: BaseModel | dict[str, Any], mode: str, specimen_path: Path,
              output_dir: Path) -> Path:
    """Write the child's job file into ``output_dir`` and return its path.

    It carries every parameter of the kind's model, validated (a dict is validated here, so
    parameters stored before one was added get its default), and what the service owns that
    the child needs: the key of the specimen the case starts from and the parameters it
    depends on. The scripts read nothing else that can change a figure and hold no defaults.
    """
    if mode not in ("prepare", "run"):
        raise ValueError(f"mode must be prepare or run, not {mode!r}")
    model = params if isinstance(params, BaseModel) else kind.validate(params)
    job = {"kind": kind.name, "params": model.model_dump(mode="json"), "mode": mode,
           "specimen_path": str(specimen_path), "output_dir": str(output_dir),
           "specimen_key": kind.specimen_hash(model), "specimen_fields": list(kind.specimen_fields)}
    output_dir.mkdir(parents=True, exist_ok=True)
    path = output_dir / "job.json"
    path.write_text(json.dumps(job, indent=1))
    return path


def command(*, kind: CaseKind, job_path: Path, threads: int = 1, launcher: str = "yade") -> list[str]:
    """argv of the child: YADE's launcher, headless, exiting when the script ends."""
    return [launcher, "-n", "-j", str(int(threads)), "-x", str(kind.script_path), str(job_path)]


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

"""A case's YADE script run directly (no service), as a user would by hand: the benchmarks' side
of their service-against-direct comparisons, and the physics tests' way of running a script."""

from __future__ import annotations

import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from core.config import get_settings
from simulations import get_kind
from simulations.runner import child_env, command, read_record, write_job


def direct_env(threads: int = 1) -> dict[str, str]:
    """A direct child's environment: the service's (runner.child_env), on the allocator that
    GRAINLAB_YADE_ALLOCATOR names (jemalloc unless set to system)."""
    return child_env(threads, get_settings().yade_allocator)


def run_direct(kind_name: str, params: dict[str, Any], workdir: Path, *, threads: int = 1,
               specimen: Path | None = None, mode: str = "run",
               env: dict[str, str] | None = None, prefix: list[str] | None = None) -> dict[str, Any]:
    """Run a case's YADE script directly in a fresh folder under ``workdir``. Returns the wall time,
    the child's record (result.json or specimen.json), its output folder and the specimen's path.
    prefix: a command the child runs under (valgrind, say)."""
    kind = get_kind(kind_name)
    model = kind.validate(params)
    out = Path(tempfile.mkdtemp(dir=workdir))
    spec_path = specimen or out / "specimen.yade.gz"
    job = write_job(kind=kind, params=model, mode=mode, specimen_path=spec_path, output_dir=out, threads=threads)
    t0 = time.perf_counter()
    argv = [*(prefix or []), *command(kind=kind, job_path=job, threads=threads)]
    proc = subprocess.run(argv, env={**direct_env(threads), **(env or {})},
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"direct run failed: {proc.stderr[-2000:]}")
    return {"wall_s": wall, "meta": read_record(out, mode), "out": out, "specimen": spec_path}

"""Throughput of a study of eight demo cases: one worker × 2 OpenMP threads against two workers
× 1 thread (cases per hour), measured one after the other in the same run.

    .venv/bin/python -m bench.bench_threads --particles 1000 --cases 8
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from devkit.stack import Stack

from .common import record


def _run(work: Path, workers: int, threads: int, n: int, cases: int, strain: float, seed0: int) -> float:
    stack = Stack(data_dir=work / f"w{workers}t{threads}", extra_env={"GRAINLAB_YADE_THREADS": str(threads)})
    stack.data_dir.mkdir(parents=True)
    for i in range(workers):
        stack.start_worker(f"worker{i}")
    stack.start_api()
    stack.wait_healthy()
    try:
        # one specimen per case (distinct seeds), as a study of independent demo cases
        spec = {"name": "threads", "kind": "triaxial", "base": {"n_particles": n, "axial_strain_max": strain},
                "sweep": {"grid": {"seed": list(range(seed0, seed0 + cases))}}}
        t0 = time.perf_counter()
        with stack.client() as c:
            sid = c.post("/api/studies", json=spec).json()["id"]
        final = stack.wait_study(sid, timeout=7200)
        assert final["state"] == "done", final
        return time.perf_counter() - t0
    finally:
        stack.stop_all()


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--strain", type=float, default=0.1)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        one_by_two = _run(Path(tmp), 1, 2, args.particles, args.cases, args.strain, 100)
        two_by_one = _run(Path(tmp), 2, 1, args.particles, args.cases, args.strain, 200)
    result = {"particles": args.particles, "cases": args.cases,
              "one_worker_two_threads_s": round(one_by_two, 1), "two_workers_one_thread_s": round(two_by_one, 1),
              "cases_per_hour_1x2": round(args.cases * 3600 / one_by_two, 1),
              "cases_per_hour_2x1": round(args.cases * 3600 / two_by_one, 1),
              "ratio_2x1_over_1x2": round(one_by_two / two_by_one, 3)}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

"""Shared specimens: the paper's triaxial study (3 pressures × 2 β_r) through the service, which
prepares 3 specimens, against the same 6 cases run directly, each preparing its own.

    .venv/bin/python -m bench.bench_sharing --particles 2000
    .venv/bin/python -m bench.bench_sharing --particles 10000 --strain 0.2 --workers 2 --parallel 2 --out F

The service runs first (``--workers 2``: two workers × one thread, as ``bin/stack`` starts it on two
cores), then the direct cases. Each direct case is one YADE child that prepares its own specimen
and shears it; ``--parallel 2`` runs two at a time, one per core, as two workers do, so that both
sides share the machine alike.
Reported: the service's wall time, the direct cases' sum (one by one, the time a user running them
by hand pays) and their wall time two at a time (sharing alone, at equal parallelism). The JSON is
written after each part, so a long run that is stopped keeps what it measured.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime
from pathlib import Path
from time import perf_counter

from client.api import Client
from devkit.stack import TOKEN
from validation import triaxial

from .common import record, run_direct, start_stack, submit_and_wait

PRESSURES, BETAS = [99, 200, 300], [0.0, 0.2]


def _span_s(attempt: dict) -> float | None:
    if not attempt.get("ended_at"):
        return None
    start, end = (datetime.fromisoformat(attempt[k]) for k in ("started_at", "ended_at"))
    return round((end - start).total_seconds(), 1)


def _round(x: float | None) -> float | None:
    return None if x is None else round(x, 1)


def service_part(base: dict, work: Path, workers: int, report_dir: Path | None) -> dict:
    stack = start_stack(work)
    try:
        for i in range(1, workers):  # the service's default is one worker per core (bin/stack)
            stack.start_worker(f"worker{i + 1}")
        spec = {"name": "bench-sharing", "kind": "triaxial", "base": base, "rerun": True,
                "sweep": {"grid": {"confining_pressure_kpa": PRESSURES, "beta_r": BETAS}}}
        final, wall = submit_and_wait(stack, spec, timeout=6 * 3600)
        with stack.client() as c:
            cases = c.get(f"/api/studies/{final['id']}/cases").json()["items"]
        if report_dir:  # the same cases against the paper's Fig 2-3 claims, as `make validate-triaxial` writes
            report_dir.mkdir(parents=True, exist_ok=True)
            with Client(stack.url, TOKEN) as client:
                rows = triaxial.case_rows(client, [final["id"]])
            n = base["n_particles"]
            triaxial.report(rows, report_dir, n, wall, how=f"`python -m bench.bench_sharing --particles {n}`, "
                                                            "the Fig 3 study alone")
    finally:
        stack.stop_all()
    # an attempt spans the case on its worker: its shear (a case is queued once its specimen is ready)
    rows = [{"point": x["point"], "specimen": x["specimen"][:12] if x["specimen"] else None,
             "attempt_s": [_span_s(a) for a in x["attempts"]], "worker": [a["worker"] for a in x["attempts"]],
             "shear_steps": x["summary"].get("shear_iterations"),
             "shear_s": _round(x["summary"].get("shear_wall_time_s")), "state": x["state"]} for x in cases]
    return {"state": final["state"], "wall_s": round(wall, 1), "cases": rows, "workers": workers,
            "specimens_prepared": len({x["specimen"] for x in cases})}


def direct_part(base: dict, work: Path, parallel: int, save) -> dict:
    points = [{"confining_pressure_kpa": p, "beta_r": b} for p in PRESSURES for b in BETAS]
    rows: list[dict] = []
    lock = threading.Lock()

    def one(point: dict) -> dict:
        r = run_direct("triaxial", {**base, **point}, work)
        attrs = r["meta"].get("attrs", {})
        row = {"point": point, "wall_s": round(r["wall_s"], 1), "shear_steps": attrs.get("shear_iterations"),
               "shear_s": _round(attrs.get("shear_wall_time_s"))}
        with lock:   # the two threads' cases, in the order they finish, saved as each one does
            rows.append(row)
            save(rows)
        return row

    t0 = perf_counter()
    with ThreadPoolExecutor(max_workers=parallel) as pool:  # each thread waits on its own YADE child
        list(pool.map(one, points))
    return {"parallel": parallel, "wall_s": round(perf_counter() - t0, 1),
            "sum_s": round(sum(r["wall_s"] for r in rows), 1), "cases": rows}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--strain", type=float, default=0.1, help="axial_strain_max of each case")
    ap.add_argument("--workers", type=int, default=1, choices=[1, 2], help="the service's workers, one thread each")
    ap.add_argument("--parallel", type=int, default=1, choices=[1, 2],
                    help="direct cases run this many at a time (default 1: strictly one by one)")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    ap.add_argument("--report", type=Path, default=None,
                    help="also write the service's cases against the paper's Fig 2-3 claims (plots, table) here")
    args = ap.parse_args(argv)
    base = {"n_particles": args.particles, "axial_strain_max": args.strain}
    result: dict = {"particles": args.particles, "axial_strain_max": args.strain, "cases": 6}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        service = service_part(base, work, args.workers, args.report)
        result.update(state=service["state"], specimens_prepared=service["specimens_prepared"],
                      shared_service_s=service["wall_s"], service_workers=args.workers, service_cases=service["cases"])
        record(result, args.out)

        def save(rows: list[dict]) -> None:
            result["direct_cases_so_far"] = rows
            record(result, args.out)

        direct = direct_part(base, work, args.parallel, save)
    result.pop("direct_cases_so_far", None)
    result.update(unshared_direct_s=direct["sum_s"], direct_cases=direct["cases"],
                  direct_parallel=direct["parallel"], direct_wall_s=direct["wall_s"],
                  speedup=round(direct["sum_s"] / service["wall_s"], 2),
                  speedup_same_parallelism=round(direct["wall_s"] / service["wall_s"], 2))
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

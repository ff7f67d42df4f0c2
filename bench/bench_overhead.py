"""Service overhead: one case through the whole service (submit, queue, worker, YADE child,
netCDF, database) against the same script run directly in YADE, in alternating pairs.

    .venv/bin/python -m bench.bench_overhead --particles 2000 --pairs 3

Both sides do the same YADE work: a preparation child and a shear child, with the same seed
(the preparation's length depends on it). Each pair uses a new seed, so that the service cannot
reuse a specimen or result of an earlier pair; the direct runs never touch the service's store.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from datetime import datetime
from pathlib import Path

from .common import record, run_direct, start_stack, submit_and_wait


def _case_end(stack, study_id: int) -> float:
    """When the study's last attempt ended, as a Unix time."""
    with stack.client() as c:
        cases = c.get(f"/api/studies/{study_id}/cases").json()["items"]  # each with its attempts
    return max(datetime.fromisoformat(a["ended_at"]).timestamp() for x in cases for a in x["attempts"])


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--strain", type=float, default=0.1)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    direct, service = [], []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        stack = start_stack(work)
        try:
            for i in range(args.pairs):
                # the same seed on both sides (the preparation's length depends on it); a new one
                # per pair so that the service cannot reuse its own earlier specimen or result
                params = {"n_particles": args.particles, "axial_strain_max": args.strain, "seed": 1000 + i}
                prep = run_direct("triaxial", params, work, mode="prepare")
                run = run_direct("triaxial", params, work, specimen=prep["specimen"])
                direct.append(prep["wall_s"] + run["wall_s"])
                spec = {"name": f"overhead-{i}", "kind": "triaxial", "base": params}
                t_submit = time.time()
                final, _ = submit_and_wait(stack, spec)
                assert final["state"] == "done", final
                # end of the case on the server's clock (same machine), not when the 0.5 s poll saw it
                service.append(_case_end(stack, final["id"]) - t_submit)
        finally:
            stack.stop_all()
    d, s = statistics.median(direct), statistics.median(service)
    result = {"particles": args.particles, "axial_strain_max": args.strain, "pairs": args.pairs,
              "direct_s": [round(x, 2) for x in direct], "service_s": [round(x, 2) for x in service],
              "median_direct_s": round(d, 2), "median_service_s": round(s, 2),
              "overhead_ratio": round(s / d, 4), "fixed_cost_per_case_s": round(s - d, 2)}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

"""Shared specimens: the paper's triaxial study (3 pressures × 2 β_r) through the service, which
prepares 3 specimens, against the same 6 cases run directly, each preparing its own.

    .venv/bin/python -m bench.bench_sharing --particles 2000
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from .common import record, run_direct, start_stack, submit_and_wait


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--strain", type=float, default=0.1, help="axial_strain_max of each case")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = ap.parse_args(argv)
    base = {"n_particles": args.particles, "axial_strain_max": args.strain}
    pressures, betas = [99, 200, 300], [0.0, 0.2]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        direct = 0.0
        for p in pressures:
            for b in betas:
                direct += run_direct("triaxial", {**base, "confining_pressure_kpa": p, "beta_r": b}, work)["wall_s"]
        stack = start_stack(work)
        try:
            spec = {"name": "bench-sharing", "kind": "triaxial", "base": base, "rerun": True,
                    "sweep": {"grid": {"confining_pressure_kpa": pressures, "beta_r": betas}}}
            final, service = submit_and_wait(stack, spec)
            with stack.client() as c:
                cases = c.get(f"/api/studies/{final['id']}/cases").json()["items"]
        finally:
            stack.stop_all()
    result = {"particles": args.particles, "axial_strain_max": args.strain, "cases": 6,
              "specimens_prepared": len({x["specimen"] for x in cases}), "state": final["state"],
              "unshared_direct_s": round(direct, 1), "shared_service_s": round(service, 1),
              "speedup": round(direct / service, 2)}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

"""Contact renewal during a long triaxial shear: the same shear with and without, side by side.

    .venv/bin/python -m bench.bench_renewal --particles 5000 --strain 0.1 --pairs 2 --out bench/results/renewal_shear.json

Prepares one specimen, then shears it to --strain from that specimen in alternating pairs:
with the contacts made again every 2000 steps (shear_renewal_steps, the default) and with
shear_renewal_steps 0 (made again once, when the specimen is loaded, as before). Both
start from the same file; the renewal is exact to round-off, but a shear is chaotic, so the
two curves part after a while: the peak and the final stress and volumetric strain are reported
for both.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from .bench_scaling import timed_run
from .common import record, run_direct

ONCE = {"shear_renewal_steps": 0}   # renewal only as the specimen is loaded


def side_by_side(once_first: bool, renewing, once) -> tuple:
    """(renewing(), once()), called in the order once_first says."""
    if once_first:
        o = once()
        return renewing(), o
    r = renewing()
    return r, once()


def summary(run: dict) -> dict:
    a = run["attrs"]
    return {"s_per_1000_steps": run["s_per_1000_steps"], "steps": run["steps"],
            "peak_deviatoric_stress_kpa": round(a["peak_deviatoric_stress"] / 1e3, 2),
            "final_deviatoric_stress_kpa": round(a["final_deviatoric_stress"] / 1e3, 2),
            "final_volumetric_strain": a.get("final_volumetric_strain")}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=5000)
    ap.add_argument("--strain", type=float, default=0.1, help="axial_strain_max of the shear")
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    params = {"n_particles": args.particles, "axial_strain_max": args.strain}
    pairs = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        prep = run_direct("triaxial", params, work, mode="prepare")
        for i in range(args.pairs):
            renewing, once = side_by_side(i % 2 == 1,
                                          lambda: timed_run("triaxial", params, work, prep["specimen"]),
                                          lambda: timed_run("triaxial", {**params, **ONCE}, work, prep["specimen"]))
            pairs.append({"renewing": summary(renewing), "once": summary(once),
                          "once_over_renewing": round(once["s_per_1000_steps"] / renewing["s_per_1000_steps"], 3)})
    result = {"particles": prep["meta"].get("particle_count"), "axial_strain_max": args.strain,
              "prepare_wall_s": round(prep["wall_s"], 1), "pairs": pairs,
              "median_once_over_renewing": statistics.median(p["once_over_renewing"] for p in pairs)}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

"""Body order: the same preparation and case with the grains made in order of x, and in
the order the packing made them, side by side.

    .venv/bin/python -m bench.bench_order --kind impact --layer 20 20 3.89 --duration 0.01 \\
        --out bench/results/order_impact_paper.json
    .venv/bin/python -m bench.bench_order --kind triaxial --particles 10000 --strain 0.01

The scripts make their grains in order of x (yade_common.in_sweep_order);
GRAINLAB_BODY_ORDER=made keeps the packing's own (random) order. Both runs go at the same
time, one per core, so they share the machine's load and memory bandwidth; each prepares
its own specimen, then runs the case from it. The deposition or compaction is chaotic, so
the two take different numbers of steps: compare ms per step, phase by phase. `x_order` is
each phase's rank correlation of the grains' ids with their x at its end.
"""

from __future__ import annotations

import argparse
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from .bench_profile import parse_assignments, timed
from .common import record

ORDERS = ("made", "x")


def prepare_and_run(kind: str, params: dict, work: Path, order: str) -> dict:
    env = {"GRAINLAB_BODY_ORDER": order}
    specimen = work / f"specimen-{order}.yade.gz"
    prep = timed(kind, params, work, "prepare", specimen, f"prepare-{order}", env)
    case = timed(kind, params, work, "run", specimen, f"case-{order}", env)
    return {"order": order, "prepare": prep, "case": case}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kind", choices=("impact", "triaxial"), default="impact")
    ap.add_argument("--layer", type=float, nargs=3, metavar=("X", "Y", "Z"), help="impact: layer_size_m")
    ap.add_argument("--particles", type=int, help="triaxial: particle_count")
    ap.add_argument("--duration", type=float, help="impact: duration_s of the case")
    ap.add_argument("--strain", type=float, help="triaxial: axial_strain_max of the case")
    ap.add_argument("--param", nargs="*", default=[], metavar="NAME=VALUE", help="other parameters")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    params = parse_assignments(args.param)
    for key, value in (("layer_size_m", args.layer), ("particle_count", args.particles),
                       ("duration_s", args.duration), ("axial_strain_max", args.strain)):
        if value:
            params[key] = value
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(max_workers=len(ORDERS)) as pool:
        futures = [pool.submit(prepare_and_run, args.kind, params, Path(tmp), o) for o in ORDERS]
        runs = {o: f.result() for o, f in zip(ORDERS, futures)}
    result: dict[str, Any] = {"kind": args.kind, "params": params, "runs": runs}
    # ms per step of the packing's order over that of x order, phase by phase
    result["speedup"] = {
        p["phase"]: round(p["ms_per_step"] / q["ms_per_step"], 3)
        for stage in ("prepare", "case")
        for p, q in zip(runs["made"][stage]["phases"], runs["x"][stage]["phases"])}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

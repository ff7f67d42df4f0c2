"""Body order: the same preparation and case with the grains made in order of x, and in
the order the packing made them, side by side.

    .venv/bin/python -m bench.bench_order --kind impact --layer 20 20 3.89 --duration 0.01 \\
        --out bench/results/order_impact_paper.json
    .venv/bin/python -m bench.bench_order --kind triaxial --particles 10000 --strain 0.01

The scripts make their grains in order of x (yade_common.in_sweep_order);
GRAINLAB_BODY_ORDER=made keeps the packing's own order: random for makeCloud (the
triaxial specimen, the `accelerated` and `plain` layers), tile by tile for the `packed`
layer. Both runs go at the same time, one per core, so they share the machine's load and
memory bandwidth: the two preparations, each making its own specimen, then the two cases,
each from its own. The deposition or compaction is chaotic, so the two take different
numbers of steps: compare ms per step, phase by phase. `x_order` is each phase's rank
correlation of the grains' ids with their x at its end.
"""

from __future__ import annotations

import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from .bench_profile import case_arguments, case_parameters, timed
from .common import record

ORDERS = ("made", "x")


def timed_in_order(kind: str, params: dict, work: Path, mode: str, order: str,
                   specimen: Path | None = None) -> dict:
    specimen = specimen or work / f"specimen-{order}.yade.gz"
    return timed(kind, params, work, mode, specimen, f"{mode}-{order}", {"GRAINLAB_BODY_ORDER": order})


def main(argv: list[str] | None = None) -> dict:
    ap = case_arguments(__doc__)
    ap.add_argument("--specimens", type=Path, nargs=2, metavar=("MADE", "X"),
                    help="run the cases from these specimens, prepared in each order (no preparation)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    params = case_parameters(args)
    stages = (("prepare", "prepare"), ("run", "case"))
    specimens = dict(zip(ORDERS, args.specimens or (None, None)))
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(max_workers=len(ORDERS)) as pool:
        runs: dict[str, dict] = {o: {"order": o, "prepare": {"phases": []}} for o in ORDERS}
        for mode, stage in stages[1:] if args.specimens else stages:   # both cases start together
            futures = {o: pool.submit(timed_in_order, args.kind, params, Path(tmp), mode, o, specimens[o])
                       for o in ORDERS}
            for o, f in futures.items():
                runs[o][stage] = f.result()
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

"""Depositing an impact layer: the three deposition methods side by side on the same layer.

    .venv/bin/python -m bench.bench_deposition --layer 4 4 2 --out bench/results/deposition.json

Prepares the same layer (same grains, same seed) with `plain` (a loose cloud falling under g,
what a new user writes first), `accelerated` (a dense cloud under 10 g, trimmed, settled under
g) and `packed` (YADE's periodic random dense packing tiled over the layer, settled under g),
directly in YADE (no service), one after the other, and reports wall time, steps, porosity and
whether the layer ended at rest. --dampings repeats each method at each deposition_damping
given (default: the parameter's default only).

    .venv/bin/python -m bench.bench_deposition --layer 8 8 3.89 --methods packed --max-dt-pwave 0.5 1 \
        --out bench/results/deposition_dt_33900.json

--max-dt-pwave runs each method with the deposition's time step capped at each of these
multiples of the P-wave step (the parameter deposition_max_dt_pwave), two caps at a time
side by side, so that both share the machine alike.
"""

from __future__ import annotations

import argparse
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .common import record, run_direct

METHODS = ("plain", "accelerated", "packed")


def measure(method: str, layer: list[float], work: Path, damping: float | None = None,
            max_dt_pwave: float | None = None) -> dict:
    params = {"layer_size_m": layer, "deposition_method": method}
    if damping is not None:
        params["deposition_damping"] = damping
    if max_dt_pwave is not None:
        params["deposition_max_dt_pwave"] = max_dt_pwave
    run = run_direct("impact", params, work, mode="prepare")
    m = run["meta"]
    stages = {st["stage"]: st["iterations"] for st in m.get("deposition_stages", [])}
    return {"method": method, "deposition_damping": m.get("deposition_damping"), "max_dt_pwave": max_dt_pwave,
            "wall_s": round(run["wall_s"], 1), "fall_steps": stages.get("fall"),
            "unbalanced_force": m.get("unbalanced_force"), "rms_speed_m_s": m.get("rms_speed_m_s"),
            "particles": m.get("particle_count"), "steps": m.get("deposition_iterations"),
            "simulated_s": round(m.get("deposition_simulated_time_s", 0.0), 2),
            "inner_porosity": round(m.get("inner_porosity", float("nan")), 4),
            "inner_bulk_density_kg_m3": round(m.get("inner_bulk_density_kg_m3", float("nan")), 1),
            "bulk_density_kg_m3": round(m.get("bulk_density_kg_m3", float("nan")), 1),
            "depth_m": round(m.get("layer_depth_m", float("nan")), 3),
            "bottom_force_over_weight": round(m["static_bottom_force_n"] / m["layer_weight_n"], 4),
            "warnings": m.get("warnings", [])}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layer", type=float, nargs=3, default=[4.0, 4.0, 2.0], metavar=("X", "Y", "Z"))
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--dampings", type=float, nargs="+", default=[None], metavar="D",
                    help="deposition_damping values to run each method at")
    ap.add_argument("--max-dt-pwave", type=float, nargs="+", default=None, metavar="CAP",
                    help="cap the deposition's time step at each of these x the P-wave step, side by side")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        if args.max_dt_pwave:
            runs = [(m, d, c) for m in args.methods for d in args.dampings for c in args.max_dt_pwave]
            with ThreadPoolExecutor(2) as pool:
                rows = list(pool.map(lambda r: measure(r[0], args.layer, Path(tmp), r[1], r[2]), runs))
        else:
            rows = [measure(m, args.layer, Path(tmp), d) for m in args.methods for d in args.dampings]
    by = {r["method"]: r for r in rows
          if (r["deposition_damping"], r["max_dt_pwave"]) == (rows[0]["deposition_damping"], rows[0]["max_dt_pwave"])}
    result = {"layer_size_m": args.layer, "paper_bulk_density_kg_m3": 1605.0, "rows": rows}
    if "plain" in by:
        result["speedup_over_plain"] = {m: round(by["plain"]["wall_s"] / r["wall_s"], 2)
                                        for m, r in by.items() if r["wall_s"]}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

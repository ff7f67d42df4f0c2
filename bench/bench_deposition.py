"""Depositing an impact layer: the three deposition methods side by side on the same layer.

    .venv/bin/python -m bench.bench_deposition --layer 4 4 2 --out bench/results/deposition.json

Prepares the same layer (same grains, same seed) with `plain` (a loose cloud falling under g,
what a new user writes first), `accelerated` (a dense cloud under 10 g, trimmed, settled under
g) and `packed` (YADE's periodic random dense packing tiled over the layer, settled under g),
directly in YADE (no service), one after the other, and reports wall time, steps, porosity and
whether the layer ended at rest. --dampings repeats each method at each deposition_damping
given (default: the parameter's default only).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from .common import record, run_direct

METHODS = ("plain", "accelerated", "packed")


def measure(method: str, layer: list[float], work: Path, damping: float | None = None) -> dict:
    params = {"layer_size_m": layer, "deposition_method": method}
    if damping is not None:
        params["deposition_damping"] = damping
    run = run_direct("impact", params, work, mode="prepare")
    m = run["meta"]
    return {"method": method, "deposition_damping": m.get("deposition_damping"), "wall_s": round(run["wall_s"], 1),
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
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [measure(m, args.layer, Path(tmp), d) for m in args.methods for d in args.dampings]
    by = {r["method"]: r for r in rows if r["deposition_damping"] == rows[0]["deposition_damping"]}
    result = {"layer_size_m": args.layer, "paper_bulk_density_kg_m3": 1605.0, "rows": rows}
    if "plain" in by:
        result["speedup_over_plain"] = {m: round(by["plain"]["wall_s"] / r["wall_s"], 2)
                                        for m, r in by.items() if r["wall_s"]}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

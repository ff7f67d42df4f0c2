"""Cost growth: seconds per thousand steps and peak memory of the YADE child against particle count.

    .venv/bin/python -m bench.bench_scaling --kind triaxial --counts 500 1000 2000 5000 10000 20000
    .venv/bin/python -m bench.bench_scaling --kind impact --counts 500 1000 2000 5000 10000 20000

Impact layers are 2 m deep and square, as wide as the count needs (packed deposition); the
impact part measured is its first 0.05 s.

Runs the preparation and a short shear directly (no service) and reads the script's own step
counts and timings; writes a PNG plot beside the JSON when --out is given (and the JSON after
every row, so a run stopped early keeps what it measured).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import tempfile
from pathlib import Path

from simulations.impact import estimated_particles

from .common import record, run_direct


IMPACT_DEPTH_M = 2.0      # impact layers: this deep, square, as wide as n particles need
IMPACT_DURATION_S = 0.05  # simulated impact time measured (the first, busiest part)


def impact_layer(n: int) -> list[float]:
    """A square layer of IMPACT_DEPTH_M holding about n particles of the paper's size."""
    per_m3 = estimated_particles([1.0, 1.0, 1.0], 0.1, 0.25)
    side = math.sqrt(n / (per_m3 * IMPACT_DEPTH_M))
    return [round(side, 3), round(side, 3), IMPACT_DEPTH_M]


def case_params(kind: str, n: int) -> dict:
    if kind == "triaxial":
        return {"n_particles": n, "axial_strain_max": 0.01}
    layer = impact_layer(n)
    return {"layer_size_m": layer, "deposition_method": "packed", "duration_s": IMPACT_DURATION_S,
            # R_b = 0.5 m where the layer is wide enough (2 R_b + 4 diameters, with 20 % spare)
            "projectile_radius_m": round(max(0.05, min(0.5, 0.4 * (layer[0] - 0.8))), 3)}


def timed_run(kind: str, params: dict, work: Path, specimen: Path) -> dict:
    run = run_direct(kind, params, work, specimen=specimen)
    attrs = run["meta"].get("attrs", {})
    steps = attrs.get("shear_iterations") or attrs.get("impact_iterations") or attrs.get("iterations") or 0
    wall = (attrs.get("shear_wall_time_s") or attrs.get("impact_wall_time_s") or attrs.get("wall_time_s")
            or run["wall_s"])
    return {"attrs": attrs, "wall_s": run["wall_s"], "steps": steps,
            "s_per_1000_steps": round(1000 * wall / steps, 4) if steps else None}


def measure(kind: str, n: int, work: Path) -> dict:
    params = case_params(kind, n)
    prep = run_direct(kind, params, work, mode="prepare")
    run = timed_run(kind, params, work, prep["specimen"])
    attrs = run["attrs"]
    n = int(attrs.get("layer_particle_count") or prep["meta"].get("particle_count") or n)
    row = {"particles": n, "prepare_wall_s": round(prep["wall_s"], 2), "run_wall_s": round(run["wall_s"], 2),
           "steps": run["steps"], "s_per_1000_steps": run["s_per_1000_steps"],
           "particle_steps_per_s": attrs.get("particle_steps_per_s"),
           "child_peak_rss_mb": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1)}
    return row


def plot(rows: list[dict], path: Path, kind: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    n = [r["particles"] for r in rows]
    a.loglog(n, [r["s_per_1000_steps"] for r in rows], "o-", label="measured")
    a.loglog(n, [rows[0]["s_per_1000_steps"] * x / n[0] for x in n], "k--", label="linear")
    a.set(xlabel="particles", ylabel="s per 1000 steps", title=f"{kind}: cost per step")
    b.plot(n, [r["child_peak_rss_mb"] for r in rows], "o-")
    b.set(xlabel="particles", ylabel="peak RSS of the YADE child [MB]", title="memory")
    for ax in (a, b):
        ax.grid(alpha=.3)
    a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kind", default="triaxial")
    ap.add_argument("--counts", type=int, nargs="+", default=[500, 1000, 2000, 5000, 10000, 20000])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    result = {"kind": args.kind, "rows": []}
    with tempfile.TemporaryDirectory() as tmp:
        for n in sorted(args.counts):
            result["rows"].append(measure(args.kind, n, Path(tmp)))
            if args.out:
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps(result, indent=2))
    if args.out:
        plot(result["rows"], args.out.with_suffix(".png"), args.kind)
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

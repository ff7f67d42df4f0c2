"""Cost growth: seconds per thousand steps and peak memory of the YADE child against particle count.

    .venv/bin/python -m bench.bench_scaling --kind triaxial --counts 500 1000 2000 5000 10000 20000

Runs the preparation and a short shear directly (no service) and reads the script's own step
counts and timings; writes a PNG plot beside the JSON when --out is given.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

from .common import record, run_direct


def measure(kind: str, n: int, work: Path) -> dict:
    params = {"n_particles": n, "axial_strain_max": 0.01} if kind == "triaxial" else {"n_particles": n}
    prep = run_direct(kind, params, work, mode="prepare")
    run = run_direct(kind, params, work, specimen=prep["specimen"])
    attrs = run["meta"].get("attrs", {})
    steps = attrs.get("shear_iterations") or attrs.get("iterations") or 0
    wall = attrs.get("shear_wall_time_s") or attrs.get("wall_time_s") or run["wall_s"]
    return {"particles": n, "prepare_wall_s": round(prep["wall_s"], 2), "run_wall_s": round(run["wall_s"], 2),
            "steps": steps, "s_per_1000_steps": round(1000 * wall / steps, 4) if steps else None,
            "particle_steps_per_s": attrs.get("particle_steps_per_s"),
            "child_peak_rss_mb": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1)}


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
    with tempfile.TemporaryDirectory() as tmp:
        rows = [measure(args.kind, n, Path(tmp)) for n in sorted(args.counts)]
    result = {"kind": args.kind, "rows": rows}
    if args.out:
        plot(rows, args.out.with_suffix(".png"), args.kind)
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

"""Table 2's magnitudes: what moves max F_boul, its time and the penetration (bench/README.md,
"Table 2's magnitudes"; simulations/IMPACT.md, "Table 2's magnitudes").

    .venv/bin/python -m bench.bench_magnitudes WORK --layer 4 4 2.5 --duration 0.05 --seeds 1 2 3 \\
        --variants none damping=0.2 projectile_no_rolling projectile_kn=0.5 \\
        --out bench/results/magnitudes.json

Each variant runs on the same layers (one per seed), so its effect is a paired difference from the
first variant, told apart from the layer-to-layer scatter. A variant is a set of words: NAME=VALUE
for a parameter of the impact kind (damping=0.2, deposition_method=plain: a parameter of the layer
makes layers of its own), and at most one change the product has no parameter for, made by
bench/yade/impact_variant.py at the release (none, projectile_no_rolling, projectile_kn=F,
wall_friction, release_gap=G). Layers are kept in WORK/layers by their specimen key, so a second call reuses them.
The record is rewritten after every run (a cut-short call keeps what ran).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from simulations import get_kind
from simulations.runner import read_record, write_job

from .bench_profile import parse_assignments
from .common import direct_env, record, run_direct

KIND = get_kind("impact")
WRAPPER = Path(__file__).resolve().parent / "yade" / "impact_variant.py"
CHANGES = ("none", "projectile_no_rolling", "projectile_kn", "wall_friction", "release_gap")
# the figures compared, from result.json's attrs and the records
FIGURES = ("max_projectile_force", "max_projectile_force_2ms", "peak_after_first_contact_s", "rise_to_90pct_s",
           "max_penetration", "penetration_at_end", "penetration_at_peak", "max_bottom_force_increase")


def split_variant(text: str) -> tuple[dict[str, Any], str]:
    """A variant's words: (the parameters it sets, the change impact_variant.py makes)."""
    words = text.split()
    changes = [w for w in words if w.partition("=")[0] in CHANGES]
    if len(changes) > 1:
        raise SystemExit(f"variant {text!r}: at most one of {', '.join(CHANGES)}")
    params = parse_assignments([w for w in words if w not in changes])
    return params, changes[0] if changes else "none"


def layer_for(params: dict[str, Any], work: Path) -> tuple[Path, dict[str, Any]]:
    """The layer these parameters need, deposited once (WORK/layers/KEY.yade.gz)."""
    model = KIND.validate(params)
    path = work / "layers" / f"{KIND.specimen_key(model)}.yade.gz"
    info_path = path.with_suffix(".json")
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        run = run_direct("impact", params, work, mode="prepare", specimen=path)
        info = run["meta"].get("info", run["meta"])
        info_path.write_text(json.dumps({"info": info, "wall_s": run["wall_s"]}, default=str))
    return path, json.loads(info_path.read_text())


def run_variant(params: dict[str, Any], change: str, layer: Path, work: Path) -> dict[str, Any]:
    """One case from `layer` through impact_variant.py; its figures and the layer's state."""
    model = KIND.validate(params)
    out = Path(tempfile.mkdtemp(dir=work))
    job = write_job(kind=KIND, params=model, mode="run", specimen_path=layer, output_dir=out, threads=1)
    t0 = time.perf_counter()
    proc = subprocess.run(["yade", "-n", "-j", "1", "-x", str(WRAPPER), change, str(job)],
                          env=direct_env(1), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{change} failed: {proc.stderr[-2000:]}")
    state = json.loads((out / "layer_state.json").read_text())
    return {"figures": run_figures(out), "layer_state": state, "wall_s": round(wall, 1), "run_dir": out.name}


def run_figures(out: Path) -> dict[str, float]:
    """A run's figures: its summary's, and from its records the peak's time after the first contact,
    the time F_boul first reaches 90 % of its maximum (the peak sits on a plateau: this one is steadier),
    the largest F_boul averaged over 2 ms, and Z at the peak and at the end."""
    attrs = read_record(out, "run")["attrs"]
    rec = np.load(out / "result.npz")
    t, z, f = rec["time"], rec["projectile_penetration"], rec["projectile_force_z"]
    ipk = int(np.argmax(f))
    figures = {k: attrs[k] for k in ("max_projectile_force", "time_of_max_projectile_force", "max_penetration",
                                     "max_bottom_force_increase", "first_contact_time", "projectile_force_onset_time",
                                     "bottom_force_lag", "end_time", "max_abs_energy_balance_error",
                                     "impulse_balance_error", "impact_iterations")}
    t0 = attrs["first_contact_time"]
    figures["peak_after_first_contact_s"] = float(t[ipk] - t0)
    figures["rise_to_90pct_s"] = float(t[int(np.argmax(f >= 0.9 * f[ipk]))] - t0)
    n = max(1, int(round(2e-3 / float(np.mean(np.diff(t))))))
    figures["max_projectile_force_2ms"] = float(np.convolve(f, np.ones(n) / n, mode="valid").max())
    figures["penetration_at_end"] = float(z[-1])
    figures["penetration_at_peak"] = float(z[ipk])
    return figures


def paired(rows: list[dict], base: str) -> dict[str, Any]:
    """Each variant's figures against the base's on the same seed: mean and spread of the differences."""
    by = {}
    for r in rows:
        by.setdefault(r["variant"], {})[r["seed"]] = r["figures"]
    out = {}
    for variant, runs in by.items():
        stats = {}
        for name in FIGURES:
            values = [f[name] for f in runs.values()]
            entry = {"mean": statistics.fmean(values), "min": min(values), "max": max(values), "n": len(values)}
            diffs = [runs[s][name] - by[base][s][name] for s in runs if s in by.get(base, {})]
            if diffs and variant != base:
                rel = [d / by[base][s][name] for d, s in zip(diffs, [s for s in runs if s in by[base]])
                       if by[base][s][name]]
                entry["paired_diff"] = {"mean": statistics.fmean(diffs), "min": min(diffs), "max": max(diffs)}
                if rel:
                    entry["paired_rel"] = {"mean": statistics.fmean(rel), "min": min(rel), "max": max(rel)}
            stats[name] = entry
        out[variant] = stats
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("work", type=Path, help="a folder for the layers and the runs (kept)")
    ap.add_argument("--layer", type=float, nargs=3, default=[4.0, 4.0, 2.5], metavar=("X", "Y", "Z"))
    ap.add_argument("--duration", type=float, default=0.05)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--param", nargs="*", default=[], metavar="NAME=VALUE", help="every case's parameters")
    ap.add_argument("--variants", nargs="+", default=["none"],
                    help="one variant per argument; the first is the base the others are paired with")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--again", type=Path, metavar="RECORD",
                    help="run nothing: recompute the figures of RECORD's runs from their folders in WORK")
    args = ap.parse_args(argv)
    if args.again:
        result = json.loads(args.again.read_text())
        for row in result["runs"]:
            row["figures"] = run_figures(args.work / row["run_dir"])
        result["paired"] = paired(result["runs"], result["variants"][0])
        record(result, args.out)
        return result
    args.work.mkdir(parents=True, exist_ok=True)
    base = {**parse_assignments(args.param), "layer_size_m": args.layer, "duration_s": args.duration}
    result: dict[str, Any] = {"base": base, "seeds": args.seeds, "variants": args.variants, "runs": [], "layers": {}}
    for seed in args.seeds:
        for variant in args.variants:
            params, change = split_variant(variant)
            case = {**base, **params, "seed": seed}
            layer, info = layer_for(case, args.work)
            result["layers"][layer.name] = {"seed": seed, **{k: info["info"].get(k) for k in (
                "deposition_method", "particle_count", "porosity", "inner_porosity", "bulk_density_kg_m3",
                "inner_bulk_density_kg_m3", "layer_depth_m", "surface_roughness_m", "deposition_wall_time_s")}}
            row = {"seed": seed, "variant": variant, "layer": layer.name, **run_variant(case, change, layer, args.work)}
            result["runs"].append(row)
            result["paired"] = paired(result["runs"], args.variants[0])
            if args.out:
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps(result, indent=2, default=str))
            print(json.dumps({"seed": seed, "variant": variant, **row["figures"],
                              "coordination": row["layer_state"]["inner_coordination"]}), flush=True)
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

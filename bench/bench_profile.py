"""Where a case's time goes: YADE's own engine timings for its preparation and its run.

    .venv/bin/python -m bench.bench_profile --kind impact --layer 20 20 3.89 --duration 0.01 \\
        --cases beta_r=0 beta_r=0.2 --out bench/results/profile_impact_paper.json

Runs the kind's script directly (no service): one preparation, then each case from it, one
after the other, or two at a time with --side-by-side (as the two default workers run them),
or each case twice at the same time with --compare 'NAME=VALUE ...': as given and with
these parameters changed on top (impact_collider=yade, impact_max_dt_pwave=0.5, ...), or
with --compare-env NAME=VALUE: with a variable of the child's process set (LD_PRELOAD= for
glibc's malloc; the scripts read none that changes a figure).
The scripts write `O.timingEnabled` figures when GRAINLAB_TIMING names a file
(yade_common.PhaseTiming); this reads them back and reports, per phase, ms per step,
particle-steps per second and each engine's share of the phase's wall time. "other" is what
no engine accounts for: Python between runs, contact renewals, output.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from simulations import get_kind

from .common import record, run_direct


def parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def split_assignment(item: str) -> tuple[str, str]:
    key, sep, value = item.partition("=")
    if not sep:
        raise SystemExit(f"expected name=value, got {item!r}")
    return key, value


def parse_assignments(items: list[str]) -> dict[str, Any]:
    return {key: parse_value(value) for key, value in map(split_assignment, items)}


def summarise(line: dict) -> dict:
    """One phase's timing line as ms per step and engine shares."""
    wall, steps = line["wall_s"], max(1, line["iterations"])
    n = line.get("particles") or line["bodies"]
    engines: dict[str, float] = {}
    calls: dict[str, int] = {}
    for e in line["engines"]:
        name = e["label"] or e["engine"]
        engines[name] = engines.get(name, 0.0) + e["time_s"]
        calls[name] = calls.get(name, 0) + e["count"]
    engines["renewals"] = line.get("renewal_wall_s", 0.0)
    engines["other"] = max(0.0, wall - sum(engines.values()))
    row = {"phase": line["phase"], "threads": line.get("threads"), "particles": n, "interactions": line["interactions"],
            "steps": line["iterations"], "wall_s": round(wall, 2),
            "ms_per_step": round(1e3 * wall / steps, 3),
            "particle_steps_per_s": round(n * steps / wall) if wall > 0 else None,
            "renewals": line.get("renewals", 0), "x_order": line.get("x_order"), "collider": line.get("collider"),
            "share": {k: round(v / wall, 4) for k, v in sorted(engines.items(), key=lambda kv: -kv[1]) if v > 0},
            "ms_per_step_by_engine": {k: round(1e3 * v / steps, 3) for k, v in engines.items() if v > 0},
            "calls": calls}
    if "ledger_wall_s" in line:   # the impact's contact ledger, inside the grainlab_impulse engine
        row["ms_per_step_ledger"] = round(1e3 * line["ledger_wall_s"] / steps, 3)
    end = line.get("marks", {}).get("fine_phase_end")
    if end and 0 < end["iterations"] < steps:   # the impact's fine time step, then the normal one
        row["fine_steps"] = end["iterations"]
        row["ms_per_step_fine"] = round(1e3 * end["wall_s"] / end["iterations"], 3)
        row["ms_per_step_after_fine"] = round(1e3 * (wall - end["wall_s"]) / (steps - end["iterations"]), 3)
    return row


def timed(kind: str, params: dict, work: Path, mode: str, specimen: Path, name: str,
          env: dict[str, str] | None = None, threads: int = 1, prefix: list[str] | None = None) -> dict:
    tf = work / f"timing-{name}.jsonl"
    run = run_direct(kind, params, work, mode=mode, specimen=specimen, threads=threads,
                     env={**(env or {}), "GRAINLAB_TIMING": str(tf)}, prefix=prefix)
    phases = [summarise(json.loads(t)) for t in tf.read_text().splitlines()]
    out = {"name": name, "wall_s": round(run["wall_s"], 2), "phases": phases}
    if mode == "run":   # the case's summary values, to see what a parameter changes besides the time
        attrs = run["meta"].get("attrs", {})
        extra = ("impact_iterations", "shear_iterations", "time_step_s", "end_time", "projectile_at_rest")
        out["summary"] = {k: attrs[k] for k in [*get_kind(kind).summary, *extra] if k in attrs}
    return out


def compare(kind: str, params: dict, work: Path, specimen: Path, name: str, case: str,
            changes: dict[str, Any] | None = None, env: dict[str, str] | None = None, threads: int = 1) -> dict:
    """One case run twice at the same time, as given and with `changes` on top of its
    parameters (key "changed") or `env` in the child's environment (key "with_env"): both
    timings, and per phase the ratio of ms per step (other / as is)."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        plain = pool.submit(timed, kind, params, work, "run", specimen, name, threads=threads)
        other = pool.submit(timed, kind, {**params, **(changes or {})}, work, "run", specimen, name + "-other",
                            env, threads=threads)
        plain, other = plain.result(), other.result()
    ratio = {a["phase"]: round(b["ms_per_step"] / a["ms_per_step"], 3)
             for a, b in zip(plain["phases"], other["phases"]) if a["phase"] == b["phase"]}
    return {"case": case, "as_is": plain, "with_env" if env else "changed": other, "ms_per_step_ratio": ratio}


def case_arguments(description: str | None) -> argparse.ArgumentParser:
    """The options that say what to run: the kind, its size and length, other parameters."""
    ap = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kind", choices=("impact", "triaxial"), default="impact")
    ap.add_argument("--layer", type=float, nargs=3, metavar=("X", "Y", "Z"), help="impact: layer_size_m")
    ap.add_argument("--particles", type=int, help="triaxial: n_particles")
    ap.add_argument("--duration", type=float, help="impact: duration_s of each case")
    ap.add_argument("--strain", type=float, help="triaxial: axial_strain_max of each case")
    ap.add_argument("--param", nargs="*", default=[], metavar="NAME=VALUE", help="base parameters")
    return ap


def case_parameters(args: argparse.Namespace) -> dict[str, Any]:
    """The parameters case_arguments' options give."""
    params = parse_assignments(args.param)
    for key, value in (("layer_size_m", args.layer), ("n_particles", args.particles),
                       ("duration_s", args.duration), ("axial_strain_max", args.strain)):
        if value:
            params[key] = value
    return params


def main(argv: list[str] | None = None) -> dict:
    ap = case_arguments(__doc__)
    ap.add_argument("--cases", nargs="*", default=[], metavar="NAME=VALUE",
                    help="one case per argument, on top of the base (default: the base alone); "
                         "an argument may hold several assignments: 'beta_r=0 damping=0.1'")
    ap.add_argument("--side-by-side", action="store_true", help="run the cases two at a time")
    ap.add_argument("--compare", metavar="'NAME=VALUE ...'",
                    help="run each case twice at the same time from the same specimen, as given and with "
                         "these parameters changed (not the specimen's), and report the ratios per phase")
    ap.add_argument("--compare-env", metavar="NAME=VALUE",
                    help="the same with this variable set in the child's environment instead (LD_PRELOAD=)")
    ap.add_argument("--specimen", type=Path, help="reuse this prepared specimen or layer file (no preparation)")
    ap.add_argument("--keep", type=Path, help="keep the prepared specimen or layer at this path")
    ap.add_argument("--prepare-threads", type=int, default=1, help="OpenMP threads of the preparation")
    ap.add_argument("--run-threads", type=int, default=1, help="OpenMP threads of each case")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    base = case_parameters(args)
    cases = [(c, {**base, **parse_assignments(c.split())}) for c in args.cases] or [("base", base)]

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        result: dict[str, Any] = {"kind": args.kind, "base": base, "side_by_side": args.side_by_side}
        specimen = args.specimen
        if specimen is None:
            specimen = args.keep or work / "specimen.yade.gz"
            result["prepare"] = timed(args.kind, base, work, "prepare", specimen, "prepare",
                                      threads=args.prepare_threads)
        if args.compare or args.compare_env:
            changes = parse_assignments(args.compare.split()) if args.compare else None
            env = dict([split_assignment(args.compare_env)]) if args.compare_env else None   # text as given
            result["compare"], result["compare_env"] = changes, args.compare_env
            result["cases"] = [compare(args.kind, p, work, specimen, f"case{i}", c, changes, env, args.run_threads)
                               for i, (c, p) in enumerate(cases)]
        else:
            with ThreadPoolExecutor(max_workers=2 if args.side_by_side else 1) as pool:
                futures = [pool.submit(timed, args.kind, p, work, "run", specimen, f"case{i}",
                                       threads=args.run_threads)
                           for i, (_, p) in enumerate(cases)]
                result["cases"] = [dict(f.result(), case=c) for (c, _), f in zip(cases, futures)]
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

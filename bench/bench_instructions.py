"""Work per contact against the grains: YADE's instructions per step, counted by valgrind.

    .venv/bin/python -m bench.bench_instructions --layers 2x2x2=LAYER_A 6x6x3.89=LAYER_B \\
        --durations 0.001 0.003 --out bench/results/instructions_impact.json

Per grain-step an impact step costs 2.5-3x more at 20,000 grains than at 2,000 (bench/README.md,
"Cost growth"). Is that more work per contact, or the same work waiting longer for memory? This
VM has no hardware counters, so callgrind counts the instructions instead: a count that does not
depend on what else the machine runs (two runs of the same case agreed to 1e-5 per step).

Each layer's case runs three times from its stored layer, one after the other: natively with the
scripts' timings (``--native-duration``: ms per step per engine, the contacts), then under callgrind
for each of the two ``--durations``, both at once, collecting inside YADE's step only (``Scene::moveToNextTimeStep``).
The difference of the two callgrind runs is the work of the steps between them, free of loading the
layer and of its contact renewal; divided by those steps and by the contacts (the mean of the two
runs' last counts) or the grains, it is the work per contact (per grain) of each engine.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from .bench_profile import parse_assignments, timed
from .common import record, run_direct

# YADE's engines as callgrind names them (inclusive counts: each with what it calls)
FUNCTIONS = {"step": "yade::Scene::moveToNextTimeStep()", "contact_loop": "yade::InteractionLoop::action()",
             "integrator": "yade::NewtonIntegrator::action()", "collider": "yade::InsertionSortCollider::action()",
             "python_engines": "yade::PyRunner::action()"}


def parse_layer(item: str) -> tuple[list[float], Path]:
    size, sep, path = item.partition("=")
    if not sep:
        raise SystemExit(f"expected XxYxZ=LAYER_FILE, got {item!r}")
    return [float(v) for v in size.split("x")], Path(path)


def valgrind_prefix(out_file: Path) -> list[str]:
    # --trace-children: the launcher may be a wrapper that execs YADE (the suite's tests/bin/yade)
    return ["valgrind", "--tool=callgrind", "--trace-children=yes", "--collect-atstart=no", "--toggle-collect=*Scene::moveToNextTimeStep*",
            f"--callgrind-out-file={out_file}"]


def inclusive_counts(out_file: Path) -> dict[str, int]:
    """Each FUNCTIONS entry's inclusive instruction count (Ir), from callgrind_annotate."""
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out_file)],
                          capture_output=True, text=True, check=True).stdout
    counts: dict[str, int] = {}
    for line in text.splitlines():
        for key, name in FUNCTIONS.items():
            if key not in counts and line.rstrip().endswith("]") and f":{name} [" in line:
                # "5,221,895 (77.4%)  ???:yade::InteractionLoop::action() [lib]": the first column
                counts[key] = int(line.split()[0].replace(",", ""))
    return counts


def callgrind_run(params: dict, work: Path, layer: Path, name: str) -> dict[str, Any]:
    out_file = work / f"callgrind-{name}.out"
    run = timed("impact", params, work, "run", layer, name, prefix=valgrind_prefix(out_file))
    return {"wall_s": run["wall_s"], "steps": int(run["summary"]["impact_iterations"]),
            "contacts_at_end": run["phases"][-1]["interactions"], "counts": inclusive_counts(out_file)}


def per_step(short: dict, long: dict, grains: int) -> dict[str, Any]:
    """The work of the steps between the two runs, per step, per contact (the mean of the contacts
    at the two runs' ends) and per grain."""
    steps = long["steps"] - short["steps"]
    contacts = 0.5 * (short["contacts_at_end"] + long["contacts_at_end"])
    row: dict[str, Any] = {"steps": steps, "contacts": round(contacts)}
    for key in FUNCTIONS:
        if key in long["counts"]:
            row[f"{key}_Ir_per_step"] = round((long["counts"][key] - short["counts"].get(key, 0)) / steps)
    row["contact_loop_Ir_per_contact"] = round(row["contact_loop_Ir_per_step"] / contacts, 1)
    row["integrator_Ir_per_grain"] = round(row["integrator_Ir_per_step"] / grains, 1)
    return row


def measure_layer(size: list[float], layer: Path, base: dict, durations: list[float], native_duration: float,
                  work: Path) -> dict[str, Any]:
    params = {**base, "layer_size_m": size}
    native = timed("impact", {**params, "duration_s": native_duration}, work, "run", layer, "native")
    phase = native["phases"][-1]
    grains, contacts = phase["particles"], phase["interactions"]
    # the two callgrind runs at the same time: their counts do not depend on what runs beside them
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = list(pool.map(lambda d: callgrind_run({**params, "duration_s": d}, work, layer, f"d{d}"),
                             sorted(durations)))
    by_engine = phase["ms_per_step_by_engine"]
    ns_contact = 1e6 * by_engine.get("InteractionLoop", 0.0) / contacts
    ns_grain = 1e6 * by_engine.get("newton", 0.0) / grains
    work_row = per_step(*runs, grains=grains)
    return {"layer_size_m": size, "grains": grains,
            "native": {"duration_s": native_duration, "steps": phase["steps"], "contacts_at_end": contacts,
                       "ms_per_step": phase["ms_per_step"], "contact_loop_ns_per_contact": round(ns_contact, 1),
                       "integrator_ns_per_grain": round(ns_grain, 1)},
            "callgrind_runs": runs, "per_step": work_row,
            # nanoseconds per instruction: what the instructions cost on this machine today
            "contact_loop_ns_per_instruction": round(ns_contact / work_row["contact_loop_Ir_per_contact"], 3),
            "integrator_ns_per_instruction": round(ns_grain / work_row["integrator_Ir_per_grain"], 3)}


def plot(rows: list[dict], path: Path) -> None:
    """Per contact (per grain), relative to the smallest layer: the instructions and the time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    n = [r["grains"] for r in rows]
    for ax, (what, ir_key, ns_key) in zip(axes, (
            ("contact loop, per contact", "contact_loop_Ir_per_contact", "contact_loop_ns_per_contact"),
            ("integrator, per grain", "integrator_Ir_per_grain", "integrator_ns_per_grain"))):
        ir = [r["per_step"][ir_key] for r in rows]
        ns = [r["native"][ns_key] for r in rows]
        ax.semilogx(n, [x / ir[0] for x in ir], "o-", label="instructions (callgrind)")
        ax.semilogx(n, [x / ns[0] for x in ns], "s-", label="wall time (YADE's timings)")
        ax.axhline(1, color="k", ls="--", lw=0.8)
        ax.set(xlabel="grains", title=what)
        ax.grid(alpha=.3)
    axes[0].set_ylabel(f"relative to {n[0]:,} grains")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layers", nargs="+", required=True, metavar="XxYxZ=LAYER_FILE",
                    help="stored impact layers (bench_profile --keep) and their layer_size_m")
    ap.add_argument("--durations", type=float, nargs=2, default=[0.001, 0.003], metavar=("SHORT", "LONG"))
    ap.add_argument("--native-duration", type=float, default=0.02,
                    help="duration_s of the native run, timed with YADE's engine timings")
    ap.add_argument("--param", nargs="*", default=["beta_r=0"], metavar="NAME=VALUE", help="the case's parameters")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    if not shutil.which("valgrind"):
        raise SystemExit("valgrind is not installed (apt-get install -y valgrind)")
    base = parse_assignments(args.param)
    result: dict[str, Any] = {"params": base, "durations_s": args.durations,
                              "native_duration_s": args.native_duration, "layers": []}
    with tempfile.TemporaryDirectory() as tmp:
        for item in args.layers:
            size, layer = parse_layer(item)
            result["layers"].append(measure_layer(size, layer, base, args.durations, args.native_duration, Path(tmp)))
    record(result, args.out)
    if args.out and len(result["layers"]) > 1:
        plot(result["layers"], args.out.with_suffix(".png"))
    return result


if __name__ == "__main__":
    main()

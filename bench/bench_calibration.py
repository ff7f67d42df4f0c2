"""Calibration studies through a throwaway stack (two workers, one thread each): a target made by grainlab
at a known φ and β_r, then

* ``--scan``: the misfit on a φ × β_r grid around it (the landscape simulations/CALIBRATION.md shows);
* ``--methods tpe,random --seeds 0,1,2``: calibrations of the same target with each method and optimiser
  seed on the same trial budget, one JSON line each (best misfit, its φ and β_r, the trial that found it),
  then the medians per method.

    .venv/bin/python -m bench.bench_calibration --particles 300 --strain 0.08 --scan --work /tmp/cal-scan
    .venv/bin/python -m bench.bench_calibration --particles 300 --strain 0.08 --trials 16 \\
        --methods tpe,random --seeds 0,1,2 --work /tmp/cal-methods
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np

from devkit.stack import Stack
from simulations import calibration as calib

TRUTH = {"friction_angle_deg": 35.0, "beta_r": 0.3}
FREE = {"friction_angle_deg": [20.0, 50.0], "beta_r": [0.0, 1.0]}
MATCH = {"deviatoric_stress": 1.0, "volumetric_strain": 0.5}
NAMES = "axial_strain,deviatoric_stress,volumetric_strain"
SCAN = {"friction_angle_deg": [25, 30, 35, 40, 45], "beta_r": [0.0, 0.15, 0.3, 0.5, 0.8]}


def run_study(stack: Stack, spec: dict, timeout: float = 7200) -> int:
    with stack.client() as c:
        r = c.post("/api/studies", json=spec)
        r.raise_for_status()
    study_id = r.json()["id"]
    state = stack.wait_study(study_id, timeout=timeout)["state"]
    if state != "done":
        raise RuntimeError(f"study {study_id} ended {state}")
    return study_id


def curves(stack: Stack, study_id: int, max_points: int) -> list[dict]:
    with stack.client() as c:
        cases = c.get(f"/api/studies/{study_id}/curves?names={NAMES}&max_points={max_points}").json()["cases"]
    return [{"point": e["point"], "curves": {n: e["variables"][n]["values"] for n in NAMES.split(",")}}
            for e in cases.values()]


def target(stack: Stack, base: dict, strain: float, pressures: list[float]) -> list[dict]:
    study_id = run_study(stack, {"name": "target", "kind": "triaxial",
                                 "base": {**base, **TRUTH, "axial_strain_max": strain},
                                 "sweep": {"grid": {"confining_pressure_kpa": pressures}}})
    found = sorted(curves(stack, study_id, 60), key=lambda e: e["point"]["confining_pressure_kpa"])
    return [{"confining_pressure_kpa": e["point"]["confining_pressure_kpa"], "curves": e["curves"]} for e in found]


def scan(stack: Stack, base: dict, strain: float, targets: list[dict]) -> list[dict]:
    """The misfit of every grid point, by the service's own objective (simulations/calibration.misfit)."""
    pressures = [t["confining_pressure_kpa"] for t in targets]
    study_id = run_study(stack, {"name": "scan", "kind": "triaxial", "base": {**base, "axial_strain_max": strain},
                                 "sweep": {"grid": {**SCAN, "confining_pressure_kpa": pressures}}})
    runs = {(e["point"]["friction_angle_deg"], e["point"]["beta_r"], e["point"]["confining_pressure_kpa"]):
            {k: np.asarray(v) for k, v in e["curves"].items()} for e in curves(stack, study_id, 2000)}
    tables = []
    subsets = [[t] for t in targets] + ([targets] if len(targets) > 1 else [])
    for chosen in subsets:  # each target alone, then all of them
        cal = calib.Calibrate.model_validate({"free": FREE, "target": chosen, "match": MATCH, "trials": 2})
        at = [t["confining_pressure_kpa"] for t in chosen]
        print(f"misfit at {at} kPa, φ (rows) × β_r (columns):", json.dumps(SCAN["beta_r"]))
        for phi in SCAN["friction_angle_deg"]:
            row = [calib.misfit(cal, [(runs[(float(phi), float(b), p)], {}) for p in at])[0]
                   for b in SCAN["beta_r"]]
            tables.append({"pressures_kpa": at, "friction_angle_deg": phi, "beta_r": SCAN["beta_r"],
                           "misfit": [round(v, 3) for v in row]})
            print(json.dumps({"friction_angle_deg": phi, "misfit": [round(v, 3) for v in row]}), flush=True)
    return tables


def methods(stack: Stack, base: dict, targets: list[dict], trials: int, names: list[str],
            seeds: list[int]) -> tuple[list[dict], list[dict]]:
    rows = []
    for method in names:
        for seed in seeds:
            spec = {"name": f"{method}-{seed}", "kind": "triaxial", "base": base,
                    "calibrate": {"free": FREE, "target": targets, "match": MATCH, "trials": trials,
                                  "parallel": 2, "method": method, "seed": seed}}
            study_id = run_study(stack, spec)
            with stack.client() as c:
                cal = c.get(f"/api/studies/{study_id}").json()["calibration"]
            best = cal["best"]
            row = {"method": method, "seed": seed, "trials": trials, "best_misfit": best["misfit"],
                   "best_trial": best["number"], **best["params"],
                   "misfit_by_trial": [t["misfit"] for t in cal["history"]]}
            rows.append(row)
            print(json.dumps(row), flush=True)
    medians = []
    for method in names:
        mine = [r for r in rows if r["method"] == method]
        medians.append({"method": method, "seeds": len(mine),
                        "median_best_misfit": statistics.median(r["best_misfit"] for r in mine),
                        "median_phi_error_deg": statistics.median(
                            abs(r["friction_angle_deg"] - TRUTH["friction_angle_deg"]) for r in mine),
                        "median_beta_r_error": statistics.median(abs(r["beta_r"] - TRUTH["beta_r"]) for r in mine)})
        print(json.dumps(medians[-1]), flush=True)
    return rows, medians


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=300)
    ap.add_argument("--strain", type=float, default=0.08)
    ap.add_argument("--pressures", default="99", help="the targets' confining pressures, kPa, comma-separated")
    ap.add_argument("--scan", action="store_true")
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--methods", default="")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--out", type=Path, help="the record as JSON (bench/results/calibration.json)")
    args = ap.parse_args(argv)
    base = {"n_particles": args.particles, "seed": 7}
    args.work.mkdir(parents=True, exist_ok=True)
    stack = Stack(data_dir=args.work, extra_env={"GRAINLAB_HEARTBEAT_S": "1"})
    stack.start_worker("w2")
    stack.start()
    record: dict = {"particles": args.particles, "strain": args.strain, "truth": TRUTH, "free": FREE,
                    "match": MATCH}
    try:
        targets = target(stack, base, args.strain, [float(p) for p in args.pressures.split(",")])
        if args.scan:
            record["scan"] = scan(stack, base, args.strain, targets)
        if args.methods:
            record["runs"], record["medians"] = methods(stack, base, targets, args.trials, args.methods.split(","),
                                                        [int(s) for s in args.seeds.split(",")])
    finally:
        stack.stop_all()
    if args.out:
        args.out.write_text(json.dumps(record, indent=1))
    return record


if __name__ == "__main__":
    main()

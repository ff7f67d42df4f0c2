"""Table 2 at the paper's size, estimated from what its service run measured, in a study's order.

    .venv/bin/python -m bench.table2_estimate --out bench/results/table2_estimate.json

No simulation: a model of the study's wall time from the paper-scale run through the service
(bench/results/paper_table2_service_progress.json, one progress sample a minute per case):

- per step, for each β_r, the cost of the fine phase and of the normal one, and from the
  samples' (iteration, simulated time) the steps per simulated second in each phase;
- a case ending at T costs fine steps × fine cost + normal steps to T × normal cost, plus what
  the steps leave out (loading the layer, writing the result: the mean gap to the three cases
  that ran whole, MEASURED_ENDS, from docs/validation/impact-213990);
- the others (five, fewer with `--known-ends`) end between 0.5 and 1.0 s (`--ends`), and the two
  workers take the cases in the order given (first free worker, next case), after the layer
  (`--layer-min`);
- `--costs`: the ms per step measured since at the paper's size by bench_profile (two cases side by
  side, one thread each, as the service runs them) instead of the service run's, the steps and
  the per-case fixed cost still the service run's.
- `--known-ends`: bench_profile results at the paper's size whose cases ran whole (to rest or to
  the study's `duration_s`): their ends replace `--ends` for those (R_b, V, β_r), so fewer cases
  are guessed.

It prints the study's wall time for the order of studies/paper-impact.yaml and for the order the
file had until 2026-12-13 (each (R_b, V) test without, then with rolling resistance), and the same
with only YADE's contact loop per step (`--floor-ms`, profiled alone at this size: bench/README.md,
"Cost growth"), a bound that no change to grainlab's own work per step can beat.
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np
import yaml

from validation.impact import BETAS, PAPER_TABLE2

from .bench_profile import parse_assignments
from .common import record

ROOT = Path(__file__).resolve().parents[1]
PROGRESS = ROOT / "bench" / "results" / "paper_table2_service_progress.json"
STUDY = ROOT / "studies" / "paper-impact.yaml"
FINE_PHASE_S = 0.1   # the run's fine_phase_s
# (R_b, V, β_r) -> (its case id in the progress file, end of the case in simulated s, its wall time
# in min): the three cases that ran whole
MEASURED_ENDS = {(0.5, 10.0, 0.0): ("1", 0.515, 38.9), (0.5, 10.0, 0.2): ("2", 0.984, 71.8),
                 (0.7, 10.0, 0.0): ("3", 0.445, 36.2)}
# each Table 2 test without, then with rolling resistance
OLD_ORDER = [(r, v, b) for r, v, *_ in PAPER_TABLE2.values() for b in BETAS]


def phase_rates(samples: list[dict]) -> tuple[float, float]:
    """Steps per simulated second in the fine phase and after it, fitted to the samples."""
    t = np.array([s["impact_time_s"] for s in samples])
    it = np.array([s["iteration"] for s in samples], dtype=float)
    fine = t < FINE_PHASE_S
    normal = t > FINE_PHASE_S + 0.02   # past the stepper's climb back to the stable step
    return float(np.polyfit(t[fine], it[fine], 1)[0]), float(np.polyfit(t[normal], it[normal], 1)[0])


def cost_model(progress: dict) -> dict[float, dict[str, float]]:
    """For β_r 0 and 0.2: ms per fine and normal step (mean of the cases) and steps per simulated s."""
    model: dict[float, dict[str, float]] = {}
    for beta in (0.0, 0.2):
        cases = [progress["cases"][case_id] for key, (case_id, _, _) in MEASURED_ENDS.items() if key[2] == beta]
        rates = [phase_rates(c["samples"]) for c in cases]
        model[beta] = {"fine_ms": float(np.mean([c["fine"]["ms_per_step"] for c in cases])),
                       "normal_ms": float(np.mean([c["normal"]["ms_per_step"] for c in cases])),
                       "fine_steps_per_s": float(np.mean([r[0] for r in rates])),
                       "normal_steps_per_s": float(np.mean([r[1] for r in rates]))}
    return model


def measured_costs(model: dict[float, dict[str, float]], profile: dict) -> dict[str, float]:
    """Replace the model's ms per fine and normal step with a bench_profile run's: a case 'beta_r=B'
    that ran past its fine phase gives both (the phase's mark), a shorter one the fine step's, and
    'beta_r=B fine_phase_s=0' the normal step's (with --compare-env, the runs as the scripts are).
    Returns the contact loop's mean ms per step."""
    loops = []
    for case in profile["cases"]:
        params = parse_assignments(case["case"].split())
        phase = (case.get("as_is") or case)["phases"][-1]
        costs = model[float(params["beta_r"])]
        if "ms_per_step_after_fine" in phase:
            costs["fine_ms"], costs["normal_ms"] = phase["ms_per_step_fine"], phase["ms_per_step_after_fine"]
        else:
            costs["normal_ms" if params.get("fine_phase_s") == 0 else "fine_ms"] = phase["ms_per_step"]
        loops.append(phase["ms_per_step_by_engine"]["InteractionLoop"])
    return float(np.mean(loops))


def known_ends(profiles: list[dict], duration_s: float) -> dict[tuple, float]:
    """(R_b, V, β_r) -> the simulated end of each case of these bench_profile runs that ran whole:
    to rest, or to the study's duration_s (where the study would stop it too)."""
    ends = {}
    for profile in profiles:
        for case in profile["cases"]:
            params = {**profile["base"], **parse_assignments(case["case"].split())}
            summary = case["summary"]
            if summary["projectile_at_rest"] or float(params["duration_s"]) >= duration_s:
                key = (float(params["projectile_radius_m"]), float(params["impact_velocity_m_s"]),
                       float(params["beta_r"]))
                ends[key] = min(float(summary["end_time"]), duration_s)
    return ends


def case_minutes(m: dict[str, float], end_s: float, floor_ms: float | None = None,
                 fine_phase_s: float = FINE_PHASE_S) -> float:
    fine = m["fine_steps_per_s"] * min(end_s, fine_phase_s)
    normal = m["normal_steps_per_s"] * max(0.0, end_s - fine_phase_s)
    if floor_ms is not None:
        return (fine + normal) * floor_ms / 60e3
    return (fine * m["fine_ms"] + normal * m["normal_ms"]) / 60e3


def makespan(minutes: list[float], workers: int = 2) -> float:
    free = [0.0] * workers
    for x in minutes:
        i = free.index(min(free))
        free[i] += x
    return max(free)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ends", type=float, nargs="*", default=[0.5, 0.75, 1.0],
                    help="end (simulated s) of the cases not run whole, one estimate per value")
    ap.add_argument("--layer-min", type=float, default=23.0,
                    help="submission to the first case: the layer (22.2 min on two threads) and its storing")
    ap.add_argument("--floor-ms", type=float, default=490.0,
                    help="YADE's contact loop per step alone at 213,990 grains (ms)")
    ap.add_argument("--fine-phase-s", type=float, default=FINE_PHASE_S,
                    help="fine_phase_s of the estimated study (the costs per step stay the measured ones)")
    ap.add_argument("--costs", type=Path, default=None,
                    help="a bench_profile result at the paper's size whose ms per step (each β_r, fine and "
                         "normal step) replace the service run's; its contact loop replaces --floor-ms")
    ap.add_argument("--known-ends", type=Path, nargs="*", default=[],
                    help="bench_profile results at the paper's size whose cases ran whole: their ends replace "
                         "--ends for those cases")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    service = cost_model(json.loads(PROGRESS.read_text()))
    model, floor_ms = copy.deepcopy(service), args.floor_ms
    if args.costs:
        floor_ms = measured_costs(model, json.loads(args.costs.read_text()))
    spec = yaml.safe_load(STUDY.read_text())
    order = [(c["projectile_radius_m"], c["impact_velocity_m_s"], c["beta_r"]) for c in spec["sweep"]["cases"]]
    ends = {key: end for key, (_, end, _) in MEASURED_ENDS.items()}
    ran_whole = known_ends([json.loads(p.read_text()) for p in args.known_ends], float(spec["base"]["duration_s"]))
    ends.update(ran_whole)
    out = {"model": model, "fine_phase_s": args.fine_phase_s, "costs": str(args.costs) if args.costs else None,
           "known_ends": [{"projectile_radius_m": r, "impact_velocity_m_s": v, "beta_r": b, "end_s": round(e, 4)}
                          for (r, v, b), e in ran_whole.items()],
           "guessed_cases": sum(1 for c in order if c not in ends),
           "floor_ms": round(floor_ms, 1), "check": {}, "estimates": []}
    for key, (_, end, wall) in MEASURED_ENDS.items():
        out["check"][str(key)] = {"measured_min": wall, "steps_min": round(case_minutes(service[key[2]], end), 1)}
    fixed = float(np.mean([c["measured_min"] - c["steps_min"] for c in out["check"].values()]))
    out["per_case_fixed_min"] = round(fixed, 2)
    for end in args.ends:
        row = {"unmeasured_cases_end_s": end}
        for name, floor in (("", None), ("contact_loop_only_", floor_ms)):
            def minutes(case, floor=floor):
                e = ends.get(case, end)
                steps = case_minutes(model[case[2]], e, floor, args.fine_phase_s)
                return steps + (fixed if floor is None else 0.0)
            for label, cases in (("file_order", order), ("old_order", OLD_ORDER)):
                row[f"{name}{label}_h"] = round((args.layer_min + makespan([minutes(c) for c in cases])) / 60, 2)
            row[f"{name}machine_time_h"] = round(sum(minutes(c) for c in order) / 60, 2)
        out["estimates"].append(row)
    record(out, args.out)
    return out


if __name__ == "__main__":
    main()

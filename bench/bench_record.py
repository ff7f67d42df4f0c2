"""Does a change keep a committed service record? One case of a recorded study, run again through the service.

    .venv/bin/python -m bench.bench_record --study studies/paper-impact-fast.yaml --case 8 \\
        --record bench/results/table2_fast_service.json --out bench/results/table2_case8_rerun.json

Takes case ``--case`` (1-based, in the order of the study file's ``sweep.cases``) of ``--study``,
submits it alone to a throwaway stack (its layer or specimen prepared afresh, on
``--prepare-threads`` threads), and compares every summary figure of the new run with the same
case's in ``--record`` (a file written while the recorded study ran: ``cases.<id>.summary``).
The report lists each figure's old and new value and their relative difference, and the largest
difference among the figures that are physics (wall times and rates left out).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import yaml

from .common import record, start_stack, submit_and_wait

# figures that measure the machine, not the physics
TIMINGS = ("wall_time", "per_s", "wall_s")


def one_case_spec(study: dict[str, Any], index: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The study reduced to its case ``index`` (1-based), and that case's point."""
    point = study["sweep"]["cases"][index - 1]
    spec = {"name": f"{study['name']}-case{index}", "kind": study["kind"], "base": study.get("base", {}),
            "sweep": {"cases": [point]}, "rerun": True}
    return spec, point


def compare(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    rows, worst = {}, (0.0, None)
    for name in sorted(set(old) & set(new)):
        a, b = old[name], new[name]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a, b)):
            continue
        rel = 0.0 if a == b else abs(b - a) / max(abs(a), abs(b))
        rows[name] = {"recorded": a, "rerun": b, "relative_difference": rel}
        if not any(t in name for t in TIMINGS) and math.isfinite(rel) and rel >= worst[0]:
            worst = (rel, name)
    return {"figures": rows, "largest_physics_difference": {"figure": worst[1], "relative": worst[0]},
            "only_recorded": sorted(set(old) - set(new)), "only_rerun": sorted(set(new) - set(old))}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--study", type=Path, required=True)
    parser.add_argument("--case", type=int, required=True, help="1-based position in the study's sweep.cases")
    parser.add_argument("--record", type=Path, required=True)
    parser.add_argument("--prepare-threads", type=int, default=2)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)

    study = yaml.safe_load(args.study.read_text())
    spec, point = one_case_spec(study, args.case)
    recorded = json.loads(args.record.read_text())["cases"][str(args.case)]
    if recorded["point"] != point:
        raise SystemExit(f"case {args.case} of the record is {recorded['point']}, of the study {point}")
    with tempfile.TemporaryDirectory() as tmp:
        stack = start_stack(Path(tmp), GRAINLAB_PREPARE_THREADS=str(args.prepare_threads))
        try:
            final, wall = submit_and_wait(stack, spec, timeout=4 * 3600)
            with stack.client() as c:
                case = c.get(f"/api/studies/{final['id']}/cases").json()["items"][0]
        finally:
            stack.stop_all()
    if case["state"] != "done":
        raise SystemExit(f"the case ended {case['state']}: {case.get('reason')}")
    report = {"study": str(args.study), "case": args.case, "point": point, "wall_s": wall,
              "case_hash": case["hash"], **compare(recorded["summary"], case["summary"])}
    worst = report["largest_physics_difference"]
    print(f"case {args.case} {point}: {wall / 60:.1f} min; largest difference {worst['relative']:.3g} "
          f"({worst['figure']})")
    for name, row in report["figures"].items():
        print(f"  {name:45s} {row['recorded']:>14.8g} {row['rerun']:>14.8g} {row['relative_difference']:9.2g}")
    record(report, args.out)


if __name__ == "__main__":
    main()

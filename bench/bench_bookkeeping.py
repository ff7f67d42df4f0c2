"""Fixed costs of the service: submission to the first YADE step, and browsing a study of 1000 cases.

    .venv/bin/python -m bench.bench_bookkeeping --cases 1000
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from .common import record, start_stack, submit_and_wait


def _time(fn, repeat: int) -> dict[str, float]:
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1000)
    samples.sort()
    return {"p50_ms": round(statistics.median(samples), 1), "max_ms": round(samples[-1], 1)}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    result: dict = {"cases": args.cases}
    with tempfile.TemporaryDirectory() as tmp:
        stack = start_stack(Path(tmp))
        try:
            small = {"n_particles": 300, "axial_strain_max": 0.01}
            submit_and_wait(stack, {"name": "warm", "kind": "triaxial", "base": small})  # specimen ready
            with stack.client() as c:
                t0 = time.perf_counter()
                study = c.post("/api/studies", json={"name": "first-step", "kind": "triaxial", "rerun": True,
                                                     "base": small}).json()
                case_id = study["cases"][0]["id"]
                while True:
                    case = c.get(f"/api/cases/{case_id}").json()
                    if case["state"] in ("done", "failed") or case["status"].get("iteration", 0) > 0:
                        break
                    time.sleep(0.02)
                result["submit_to_first_progress_s"] = round(time.perf_counter() - t0, 2)
                attempt = case["attempts"][0]
                from datetime import datetime

                created = datetime.fromisoformat(study["created_at"])
                started = datetime.fromisoformat(attempt["started_at"])
                result["submit_to_claim_s"] = round((started - created).total_seconds(), 3)
                stack.stop("worker")  # nothing of the big study runs: we time bookkeeping only
                big = c.post("/api/studies", json={"name": "big", "kind": "triaxial", "base": small,
                                                   "sweep": {"grid": {"seed": list(range(args.cases))}}})
                big.raise_for_status()
                sid = big.json()["id"]
                result["submit_1000_s"] = round(big.elapsed.total_seconds(), 2)
                result["get_study"] = _time(lambda: c.get(f"/api/studies/{sid}").raise_for_status(), args.repeat)
                result["list_cases"] = _time(lambda: c.get(f"/api/studies/{sid}/cases").raise_for_status(),
                                             max(3, args.repeat // 4))
                result["list_studies"] = _time(lambda: c.get("/api/studies").raise_for_status(), args.repeat)
        finally:
            stack.stop_all()
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

"""Does a case repeat to the bit? The same impact cases run again and again from one layer.

    .venv/bin/python -m bench.bench_repeat --layer 3 3 2 --duration 0.1 --runs 40 --studies 10 \\
        --out bench/results/repeat_2419.json

The service serves a finished case again when an identical one is submitted (``cache_hit``),
which is right only if running it again would give the same figures. This prepares one layer,
runs each case ``--runs`` times directly (two YADE children at a time, as the two default
workers run), then, with ``--studies N``, submits a study of the same cases N times to a
throwaway stack of two worker slots with ``rerun: true`` (each case in a new child on whichever
slot takes it). Each run's recorded arrays are hashed; the report gives, per case, how many
distinct results came out (1: it repeats) and the first record's strain energy, the sum over
the contacts that differed in the last digits when a case did not repeat (bench/README.md).
"""

from __future__ import annotations

import argparse
import hashlib
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from simulations.runner import RESULT_ARRAYS, read_result

from .bench_profile import parse_assignments
from .common import record, run_direct, start_stack, submit_and_wait

DEFAULT_CASES = ["impact_velocity_m_s=16.6 beta_r=0.2", "impact_velocity_m_s=16.6 beta_r=0"]


def digest(arrays: dict[str, np.ndarray]) -> tuple[str, float]:
    h = hashlib.sha256()
    for name in sorted(arrays):
        h.update(name.encode())
        h.update(np.ascontiguousarray(arrays[name], dtype=np.float64).tobytes())
    return h.hexdigest()[:16], float(arrays["strain_energy"][0])


def direct_run(base: dict, case: dict, work: Path, layer: Path) -> tuple[str, float]:
    out = run_direct("impact", {**base, **case}, work, specimen=layer)["out"]
    return digest(read_result(out)[0])   # every array the script records


def recorded_names(work: Path) -> list[str]:
    """The arrays a direct run recorded (result.npz), to hash the same ones from a result.nc."""
    return sorted(read_result(next(work.glob(f"*/{RESULT_ARRAYS}")).parent)[0])


def service_runs(base: dict, cases: list[dict], work: Path, studies: int,
                 names: list[str]) -> list[list[tuple[str, float]]]:
    """Per study, per case (in the given order): its digest, from the case's result.nc."""
    stack = start_stack(work)
    stack.start_worker("worker2")
    out = []
    try:
        for k in range(studies):
            spec = {"name": f"repeat-{k}", "kind": "impact", "base": base, "rerun": True,
                    "sweep": {"cases": cases}}
            final, _ = submit_and_wait(stack, spec)
            if final["state"] != "done":
                raise RuntimeError(f"study {final['id']} ended {final['state']}")
            with stack.client() as c:
                items = c.get(f"/api/studies/{final['id']}/cases").json()["items"]
                row = []
                for item in sorted(items, key=lambda i: i["id"]):
                    path = work / f"case-{item['id']}.nc"
                    path.write_bytes(c.get(f"/api/cases/{item['id']}/result.nc").content)
                    with xr.open_dataset(path) as ds:
                        row.append(digest({name: ds[name].values for name in names}))
            out.append(row)
    finally:
        stack.stop_all()
    return out


def summary(label: str, results: list[tuple[str, float]]) -> dict[str, Any]:
    digests = sorted({d for d, _ in results})
    return {"case": label, "runs": len(results), "distinct_results": len(digests),
            "first_strain_energy": sorted({e for _, e in results}), "digests": digests}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layer", type=float, nargs=3, default=[3.0, 3.0, 2.0], metavar=("X", "Y", "Z"))
    ap.add_argument("--duration", type=float, default=0.1, help="duration_s of each case")
    ap.add_argument("--projectile-radius", type=float, default=0.35)
    ap.add_argument("--cases", nargs="+", default=DEFAULT_CASES, help="each case as 'name=value ...'")
    ap.add_argument("--runs", type=int, default=10, help="direct runs of each case")
    ap.add_argument("--studies", type=int, default=0, help="studies of the cases through a throwaway stack")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)

    base = {"layer_size_m": list(args.layer), "duration_s": args.duration,
            "projectile_radius_m": args.projectile_radius}
    cases = [parse_assignments(c.split()) for c in args.cases]
    with tempfile.TemporaryDirectory(prefix="grainlab-repeat-") as tmp:
        work = Path(tmp)
        layer = work / "layer.yade.gz"
        prep = run_direct("impact", base, work, mode="prepare", specimen=layer)
        jobs = [(i, case) for _ in range(args.runs) for i, case in enumerate(cases)]
        with ThreadPoolExecutor(2) as pool:
            done = list(pool.map(lambda job: (job[0], direct_run(base, job[1], work, layer)), jobs))
        result: dict[str, Any] = {
            "layer_size_m": list(args.layer), "particles": prep["meta"].get("particle_count"),
            "duration_s": args.duration,
            "direct": [summary(args.cases[i], [r for j, r in done if j == i]) for i in range(len(cases))]}
        if args.studies:
            rows = service_runs(base, cases, work / "stack", args.studies, recorded_names(work))
            result["service"] = [summary(args.cases[i], [row[i] for row in rows]) for i in range(len(cases))]
            # the service runs the same script on the same layer: the same figures as by hand
            result["service_matches_direct"] = all(
                s["digests"] == d["digests"] for s, d in zip(result["service"], result["direct"]))
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()

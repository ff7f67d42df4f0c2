"""One study case run directly, on one thread, from any checkout of grainlab; two such runs compared.

    python bench/compare_checkouts.py run --checkout OLD --study studies/paper-impact-fast.yaml --case 8 --out A
    python bench/compare_checkouts.py run --checkout NEW --study studies/paper-impact-fast.yaml --case 8 --out B
    .venv/bin/python bench/compare_checkouts.py compare A B

``run`` prepares the case's specimen or layer and runs the case from it, both on one thread (a
one-thread YADE child repeats to the bit), with the checkout's own code: its ``run_direct``
(``devkit.direct`` today, ``bench.common`` before it existed), its parameter models and its
scripts. It copies each child's output folder to OUT/prepare and OUT/run. ``compare`` reports
every figure of the two runs' records (specimen.json, result.json, result.npz) that differs,
leaving out what measures the machine (bench/README.md, "The refactor of the YADE child").
The script is standalone, so that it runs from a checkout that does not hold it.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def _case_params(study_file: Path, index: int) -> tuple[str, dict[str, Any]]:
    """The kind and the parameters of the study's case ``index`` (1-based, in the sweep's order)."""
    import yaml

    study = yaml.safe_load(study_file.read_text())
    cases = study["sweep"]["cases"]
    if not 1 <= index <= len(cases):
        raise SystemExit(f"--case must be 1..{len(cases)} for {study_file}")
    return study["kind"], {**study.get("base", {}), **cases[index - 1]}


def run(checkout: Path, study_file: Path, index: int, out: Path) -> None:
    sys.path.insert(0, str(checkout.resolve()))  # the checkout's packages, ahead of the installed ones
    try:
        from devkit.direct import run_direct
    except ImportError:
        from bench.common import run_direct
    kind, params = _case_params(study_file, index)
    out.mkdir(parents=True, exist_ok=True)
    timings = {"checkout": str(checkout), "kind": kind, "params": params}
    with tempfile.TemporaryDirectory(dir=out) as work:
        t0 = time.perf_counter()
        prep = run_direct(kind, params, Path(work), threads=1, mode="prepare")
        timings["prepare_wall_s"] = time.perf_counter() - t0
        shutil.copytree(prep["out"], out / "prepare", dirs_exist_ok=True)
        (out / "timings.json").write_text(json.dumps(timings, indent=2))
        t0 = time.perf_counter()
        case = run_direct(kind, params, Path(work), threads=1, specimen=prep["specimen"])
        timings["run_wall_s"] = time.perf_counter() - t0
        shutil.copytree(case["out"], out / "run", dirs_exist_ok=True)
    (out / "timings.json").write_text(json.dumps(timings, indent=2))
    print(json.dumps(timings, indent=2))


def compare(a: Path, b: Path) -> int:
    """Print each figure that differs between two ``run`` folders; the number of them."""
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from devkit.figures import scalars

    differing = 0
    for name in ("prepare/specimen.json", "run/result.json"):
        left, right = (scalars(json.loads((d / name).read_text())) for d in (a, b))
        for key in sorted(left.keys() | right.keys()):
            if left.get(key) != right.get(key):
                differing += 1
                print(f"{name}: {key}: {left.get(key)!r} against {right.get(key)!r}")
        print(f"{name}: {len(left.keys() & right.keys())} figures in both")
    with np.load(a / "run/result.npz") as left, np.load(b / "run/result.npz") as right:
        for key in sorted(set(left.files) | set(right.files)):
            if key not in left.files or key not in right.files:
                differing += 1
                print(f"result.npz: {key} in one run only")
            elif not np.array_equal(left[key], right[key], equal_nan=True):
                differing += 1
                print(f"result.npz: {key}: max difference {np.nanmax(np.abs(left[key] - right[key]))!r}")
        print(f"result.npz: {len(set(left.files) & set(right.files))} arrays in both")
    print("the same to the bit" if differing == 0 else f"{differing} figures differ")
    return differing


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="prepare and run one case of a study on one thread from a checkout")
    r.add_argument("--checkout", type=Path, required=True)
    r.add_argument("--study", type=Path, required=True)
    r.add_argument("--case", type=int, required=True, help="the case's place in the sweep's list, from 1")
    r.add_argument("--out", type=Path, required=True)
    c = sub.add_parser("compare", help="the figures that differ between two run folders")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = parser.parse_args(argv)
    if args.command == "run":
        run(args.checkout, args.study, args.case, args.out)
        return 0
    return 1 if compare(args.a, args.b) else 0


if __name__ == "__main__":
    sys.exit(main())

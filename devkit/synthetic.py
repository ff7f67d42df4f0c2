"""A study of finished triaxial cases with synthetic curves, stored through storage/ as a worker
would store them (claim, result file, finish), without running YADE: what the API and the
dashboard have to serve for hundreds of cases.

    python -m devkit.synthetic --grid beta_r=0,0.1,0.2 confining_pressure_kpa=100,150

runs in the environment of the stack it seeds (GRAINLAB_DATA_DIR, GRAINLAB_DATABASE_URL) and
prints the study's id and then its case ids, one per line.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BASE = {"n_particles": 100, "axial_strain_max": 0.2}


def curves(params: dict[str, Any], points: int = 400) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Curves shaped like a drained triaxial test: a peak that rises with β_r and the pressure."""
    b, p = params["beta_r"], params["confining_pressure_kpa"] * 1e3
    e = np.linspace(0, params["axial_strain_max"], points)
    q = p * (1 + b) * 1.5 * (1 - np.exp(-e / 0.01)) * (1 + 0.3 * np.exp(-((e - 0.04) / 0.03) ** 2))
    arrays = {"axial_strain": e, "deviatoric_stress": q, "volumetric_strain": -0.05 * e + (0.2 + b) * e ** 1.5,
              "mean_stress": p + q / 3, "porosity": 0.373 + 0.1 * e, "coordination_number": 4.5 - 3 * e,
              "inertial_number": np.full_like(e, 1e-3), "unbalanced_force": np.full_like(e, 0.01)}
    return arrays, {"peak_deviatoric_stress": float(q.max()), "axial_strain_at_peak": float(e[q.argmax()])}


def seed_study(name: str, grid: dict[str, list], base: dict[str, Any] | None = None,
               warnings: dict[int, list[str]] | None = None) -> tuple[int, list[int]]:
    """Store the study and finish every case with a synthetic result; (study id, case ids).

    ``warnings`` gives cases (by their position in sweep order) the warnings a YADE script would
    have reported: they go to the case's summary and file as the worker puts them."""
    from api.submission import store_study, validate_spec
    from storage import cases as cs, files, results
    from storage.db import session_scope

    spec_json = {"name": name, "kind": "triaxial", "base": {**BASE, **(base or {})}, "sweep": {"grid": grid}}
    spec, expanded = validate_spec(spec_json, max_cases=100_000)
    with session_scope() as session:  # one transaction: no worker sees these cases queued
        study = store_study(session=session, spec=spec, cases=expanded)
        session.flush()
        study_id, todo = study.id, [(c.id, dict(c.params), c.hash) for c in study.cases]
        for index, (case_id, params, case_hash) in enumerate(todo):
            attempt = cs.claim_case(session=session, case_id=case_id, worker="synthetic")
            if attempt is None:  # already done: an identical case was stored before
                continue
            arrays, summary = curves(params)
            if (warnings or {}).get(index):
                summary["warnings"] = list(warnings[index])
            ds = results.build_case_dataset(kind_name="triaxial", arrays=arrays, attrs=summary, params=params,
                                            case_hash=case_hash, provenance={"synthetic": 1})
            relative = files.case_result_path(case_id, attempt.number)
            checksum = results.write_dataset(relative, ds)
            cs.finish_case(session=session, case_id=case_id, attempt_id=attempt.id, outcome="done",
                           result_path=relative, checksum=checksum, summary=summary)
    return study_id, [case_id for case_id, _, _ in todo]


def seed_into(env: dict[str, str], name: str, grid: dict[str, list], base: dict[str, Any] | None = None,
              warnings: dict[int, list[str]] | None = None) -> tuple[int, list[int]]:
    """seed_study in a child process with a stack's environment (its data directory and database)."""
    argv = [sys.executable, "-m", "devkit.synthetic", "--name", name, "--grid",
            *(f"{k}={','.join(str(v) for v in values)}" for k, values in grid.items()),
            "--base", *(f"{k}={v}" for k, v in (base or {}).items()),
            "--warn", *(f"{i}:{text}" for i, texts in (warnings or {}).items() for text in texts)]
    out = subprocess.run(argv, env=env, cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"seeding the synthetic study failed:\n{out.stderr[-3000:]}")
    study_id, *ids = (int(line) for line in out.stdout.split())
    return study_id, ids


def grid_of(side: int) -> dict[str, list]:
    """side × side cases: β_r 0, 0.1, ... against confining pressures 100, 150, ... kPa."""
    return {"beta_r": [round(0.1 * i, 2) for i in range(side)],
            "confining_pressure_kpa": [100.0 + 50 * i for i in range(side)]}


def page_urls(study_id: int, case_id: int) -> list[str]:
    """The dashboard's pages and every API answer they draw from, for a study and one of its cases."""
    names = "axial_strain,deviatoric_stress,volumetric_strain"
    return ["/", "/new", f"/studies/{study_id}", f"/cases/{case_id}",
            "/api/studies?limit=25", "/api/kinds", "/api/study-files", f"/api/studies/{study_id}",
            f"/api/studies/{study_id}/cases", f"/api/studies/{study_id}/curves?names={names}&max_points=150",
            f"/api/cases/{case_id}", f"/api/cases/{case_id}/curves?max_points=1000"]


def _values(text: str) -> list:
    return [float(v) if any(c in v for c in ".e") else int(v) for v in text.split(",")]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--name", default="synthetic")
    ap.add_argument("--grid", nargs="+", required=True, metavar="NAME=V1,V2,...")
    ap.add_argument("--base", nargs="*", default=[], metavar="NAME=V")
    ap.add_argument("--warn", nargs="*", default=[], metavar="CASE:TEXT",
                    help="a warning for the case at that position in sweep order (0 first)")
    args = ap.parse_args(argv)
    grid = {k: _values(v) for k, v in (item.split("=", 1) for item in args.grid)}
    base = {k: _values(v)[0] for k, v in (item.split("=", 1) for item in args.base)}
    warnings: dict[int, list[str]] = {}
    for item in args.warn:
        index, text = item.split(":", 1)
        warnings.setdefault(int(index), []).append(text)
    study_id, ids = seed_study(args.name, grid, base, warnings)
    print(study_id, *ids, sep="\n")


if __name__ == "__main__":
    main()

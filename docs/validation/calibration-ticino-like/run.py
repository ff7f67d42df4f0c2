"""Run studies/calibration-ticino-like.yaml on a throwaway stack (two workers, one thread each) and write
this folder's trials.json, study.nc and plots.

    .venv/bin/python docs/validation/calibration-ticino-like/run.py --work /tmp/ticino
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402
import yaml  # noqa: E402

from devkit.stack import Stack  # noqa: E402
from simulations import calibration as calib  # noqa: E402

PAPER = {"friction_angle_deg": 45.0, "beta_r": 0.2}


def spec() -> dict:
    """The study file with its target's CSV read and sent inline, as `grainlab calibrate` does."""
    data = yaml.safe_load((ROOT / "studies" / "calibration-ticino-like.yaml").read_text())
    for target in data["calibrate"]["target"]:
        path = ROOT / "studies" / target.pop("csv")
        target["csv"] = {"text": path.read_text(), "stress_unit": target.pop("stress_unit"),
                         "strain_unit": str(target.pop("strain_unit"))}
    return data


def plots(ds: xr.Dataset, cal: dict) -> None:
    fig, ax = plt.subplots(figsize=(6, 3.6))
    misfit = ds["misfit"].values
    ax.plot(ds["trial"], misfit, "o", label="trial")
    ax.plot(ds["trial"], [min(misfit[: i + 1]) for i in range(len(misfit))], "-", label="best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel("misfit")
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE / "misfit.png", dpi=110)

    fig, ax = plt.subplots(figsize=(6, 4.2))
    points = ax.scatter(ds["friction_angle_deg"], ds["beta_r"], c=misfit, cmap="viridis_r")
    ax.plot([45], [0.2], "r*", markersize=14, label="the paper's (45°, 0.2)")
    best = cal["best"]["params"]
    ax.plot([best["friction_angle_deg"]], [best["beta_r"]], "kx", markersize=12, label="best trial")
    fig.colorbar(points, label="misfit")
    ax.set_xlabel("friction angle φ (degree)")
    ax.set_ylabel("β_r")
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE / "trials.png", dpi=110)

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(ds["target_axial_strain"][0] * 100, ds["target_deviatoric_stress"][0] / 1e3, "ko",
            label="Ticino-like target (from the paper's text)")
    q = ds["deviatoric_stress"].sel(trial=cal["best"]["number"])
    ax.plot(ds["axial_strain"] * 100, q / 1e3, "-", label=f"best trial {cal['best']['number']}: "
            f"φ {best['friction_angle_deg']:.1f}°, β_r {best['beta_r']:.3f}")
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("deviatoric stress q (kPa)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE / "best.png", dpi=110)


def paper_case(stack: Stack, c, stored: dict) -> dict:
    """The same base at the paper's φ = 45°, β_r = 0.2, scored by the calibration's own misfit."""
    block = calib.Calibrate.model_validate(stored["calibrate"])
    base = {**stored["base"], **PAPER, "confining_pressure_kpa": 99.0,
            "axial_strain_max": calib.round_up(block.top_strain())}
    r = c.post("/api/studies", json={"name": "ticino-like-paper-parameters", "kind": "triaxial", "base": base})
    r.raise_for_status()
    stack.wait_study(r.json()["id"], timeout=3600)
    names = "axial_strain,deviatoric_stress,volumetric_strain"
    entry = next(iter(c.get(f"/api/studies/{r.json()['id']}/curves?names={names}&max_points=2000")
                      .json()["cases"].values()))
    curves = {n: np.asarray(entry["variables"][n]["values"]) for n in names.split(",")}
    value, parts = calib.misfit(block, [(curves, {})])
    return {"params": PAPER, "misfit": value, "parts": parts,
            "peak_deviatoric_stress": float(curves["deviatoric_stress"].max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--paper-only", type=int, metavar="STUDY_ID",
                    help="only run the paper's parameters against the stored calibration STUDY_ID in --work")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    stack = Stack(data_dir=args.work, extra_env={"GRAINLAB_HEARTBEAT_S": "2"})
    stack.start_worker("w2")
    stack.start()
    try:
        if args.paper_only:
            with stack.client() as c:
                stored = c.get(f"/api/studies/{args.paper_only}").json()["spec"]
                paper = paper_case(stack, c, stored)
            (HERE / "paper-parameters.json").write_text(json.dumps(paper, indent=1))
            return
        with stack.client() as c:
            r = c.post("/api/studies", json=spec())
            r.raise_for_status()
            study_id = r.json()["id"]
            study = stack.wait_study(study_id, timeout=4 * 3600)
            cal = c.get(f"/api/studies/{study_id}").json()["calibration"]
            (HERE / "trials.json").write_text(json.dumps({"state": study["state"], "calibration": cal}, indent=1))
            (args.work / "study.nc").write_bytes(c.get(f"/api/studies/{study_id}/dataset.nc").content)
            cases = c.get(f"/api/studies/{study_id}/cases").json()["items"]
            warnings = sorted({w for case in cases for w in case["summary"].get("warnings", [])})
            (HERE / "warnings.json").write_text(json.dumps(warnings, indent=1))
            paper = paper_case(stack, c, study["spec"])
            (HERE / "paper-parameters.json").write_text(json.dumps(paper, indent=1))
        with xr.open_dataset(args.work / "study.nc") as ds:
            plots(ds.load(), cal)
    finally:
        stack.stop_all()


if __name__ == "__main__":
    main()

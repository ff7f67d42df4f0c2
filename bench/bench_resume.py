"""A triaxial case resumed from its checkpoints against the same case uninterrupted, and against
valid runs of it that differ only in where their contacts are renewed (simulations/TRIAXIAL.md,
"Checkpoints"): one thread, direct children, one line of figures per run.

    .venv/bin/python -m bench.bench_resume --particles 600 --strain 0.15 --work /tmp/resume
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
from pathlib import Path

import numpy as np

from devkit.checkpoints import run_child
from simulations import get_kind
from simulations.runner import read_record, read_result, write_job

KIND = get_kind("triaxial")
FINALS = ("peak_deviatoric_stress", "final_volumetric_strain", "final_porosity", "final_deviatoric_stress")
ARRAYS = ("deviatoric_stress", "volumetric_strain", "porosity")


def job(work: Path, name: str, params: dict, mode: str = "run", checkpoints: bool = False) -> Path:
    shutil.rmtree(work / name, ignore_errors=True)
    return write_job(kind=KIND, params=params, mode=mode, specimen_path=work / "specimen.yade.gz",
                     output_dir=work / name, checkpoint_dir=work / "ck" if checkpoints else None,
                     checkpoint_interval_s=0.05, checkpoint_max_share=1.0)


def run(job_path: Path, kill_at: float | None = None) -> dict | None:
    """The child to its end (its record and arrays), or SIGKILLed once it checkpointed at kill_at."""
    code, err = run_child(KIND, job_path, kill_at)
    if kill_at is not None:
        if code != -signal.SIGKILL:
            raise RuntimeError(f"the child ended before {kill_at}: {err[-2000:]}")
        return None
    if code != 0:
        raise RuntimeError(err[-2000:])
    mode = json.loads(job_path.read_text())["mode"]
    if mode == "prepare":
        return {"record": read_record(job_path.parent, mode), "arrays": {}}
    arrays, record = read_result(job_path.parent)
    return {"record": record, "arrays": arrays}


def against(label: str, this: dict, ref: dict) -> dict:
    a, r = this["arrays"], ref["arrays"]
    m = min(len(a["time"]), len(r["time"]))
    row = {"run": label,
           **{k: this["record"]["attrs"][k] / ref["record"]["attrs"][k] - 1 for k in FINALS},
           **{f"max_diff_{k}": float(np.max(np.abs(a[k][:m] - r[k][:m])) / np.max(np.abs(r[k]))) for k in ARRAYS}}
    print(json.dumps({k: (round(v, 5) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=600)
    ap.add_argument("--strain", type=float, default=0.15)
    ap.add_argument("--kills", type=float, nargs="*", default=[0.4, 0.5, 0.6, 0.7, 0.8])
    ap.add_argument("--renewals", type=int, nargs="*", default=[199, 201, 250, 400])
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    base = {"n_particles": args.particles, "axial_strain_max": args.strain, "shear_renewal_steps": 200}
    args.work.mkdir(parents=True, exist_ok=True)
    run(job(args.work, "prepare", base, mode="prepare"))
    whole = run(job(args.work, "whole", base))
    rows = []
    for kill in args.kills:
        shutil.rmtree(args.work / "ck", ignore_errors=True)
        path = job(args.work, f"kill-{kill}", base, checkpoints=True)
        run(path, kill_at=kill)
        resumed = run(path)
        rows.append(against(f"resumed from {resumed['record']['resumed_from']['fraction']:.2f}", resumed, whole))
    for steps in args.renewals:
        rows.append(against(f"renewed every {steps}", run(job(args.work, f"every-{steps}",
                                                                {**base, "shear_renewal_steps": steps})), whole))
    if args.out:
        args.out.write_text(json.dumps({"case": base, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()

"""How close a resumed impact is to the uninterrupted one (simulations/IMPACT.md, "Checkpoints"):

    .venv/bin/python -m bench.yade.impact_resume WORKDIR [--layer LX LY H] [--radius R]
        [--duration T] [--renewal N] [--kill 0.3 0.6 ...]

One layer deposited in WORKDIR (kept there: a second call reuses it), then on one thread: the
case twice without checkpoints (is it deterministic?), once writing a checkpoint at every renewal
pause (does writing move a figure?), and once per --kill fraction SIGKILLed as soon as it has
written a checkpoint at that fraction of the case or beyond, then run again to resume. Prints one
JSON line per comparison: for each array, whether it is the reference's to the bit and its largest
difference relative to the reference's largest |value|; the summary figures of both; for a resumed
run, the size of each checkpoint's scene file it found.
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import time
from pathlib import Path

import numpy as np

from devkit.checkpoints import run_child
from simulations import get_kind
from simulations.runner import write_job

KIND = get_kind("impact")
SUMMARY = ("max_projectile_force", "max_bottom_force_increase", "final_penetration",
           "max_abs_energy_balance_error", "impact_iterations", "contacts_opened", "layer_particle_count")


class Case:
    def __init__(self, work: Path, params: dict):
        self.work, self.params = work, params

    def job(self, name: str, *, mode: str = "run", interval: float | None = None) -> Path:
        out = self.work / name
        shutil.rmtree(out, ignore_errors=True)
        ck = None if interval is None else self.work / f"ck-{name}"
        if ck is not None:
            shutil.rmtree(ck, ignore_errors=True)
        return write_job(kind=KIND, params=self.params, mode=mode, specimen_path=self.work / "layer.yade.gz",
                         output_dir=out, checkpoint_dir=ck, checkpoint_interval_s=interval or 1.0,
                         checkpoint_max_share=1.0)

    def run(self, job: Path, kill_at: float | None = None) -> dict | None:
        code, err = run_child(KIND, job, kill_at)
        if kill_at is not None:
            if code != -signal.SIGKILL:
                raise RuntimeError(f"the child ended before {kill_at}: {err[-2000:]}")
            return None
        if code != 0:
            raise RuntimeError(err[-2000:])
        name = "specimen.json" if json.loads(job.read_text())["mode"] == "prepare" else "result.json"
        return json.loads((job.parent / name).read_text())


def arrays(job: Path) -> dict[str, np.ndarray]:
    with np.load(job.parent / "result.npz") as z:
        return {k: z[k] for k in z.files}


def compare(what: str, ref: tuple[dict, dict], other: tuple[dict, dict], **extra) -> dict:
    (ra, aa), (rb, ab) = ref, other
    rows = {}
    for k in sorted(aa):
        a, b = aa[k], ab[k]
        if len(a) != len(b):
            rows[k] = {"records": [len(a), len(b)]}
            continue
        scale = float(np.max(np.abs(a))) or 1.0
        rows[k] = {"bit_equal": bool(np.array_equal(a, b)), "max_rel_diff": float(np.max(np.abs(a - b))) / scale}
    line = {"compare": what, **extra, "arrays": rows,
            "summary": {k: [ra["attrs"][k], rb["attrs"][k]] for k in SUMMARY}}
    print(json.dumps(line), flush=True)
    return line


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("work", type=Path)
    ap.add_argument("--layer", type=float, nargs=3, default=[2.0, 2.0, 0.9])
    ap.add_argument("--radius", type=float, default=0.3)
    ap.add_argument("--duration", type=float, default=0.06)
    ap.add_argument("--renewal", type=int, default=20)
    ap.add_argument("--kill", type=float, nargs="*", default=[0.6])
    a = ap.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    case = Case(a.work, {"layer_size_m": a.layer, "projectile_radius_m": a.radius, "duration_s": a.duration,
                         "fine_phase_s": 0.01, "impact_renewal_steps": a.renewal})
    if not (a.work / "layer.yade.gz").exists():
        case.run(case.job("prepare", mode="prepare"))
    ref = []
    for name in ("plain-a", "plain-b"):
        job = case.job(name)
        t0 = time.perf_counter()
        ref.append((case.run(job), arrays(job)))
        print(json.dumps({"run": name, "wall_s": time.perf_counter() - t0}), flush=True)
    compare("uninterrupted twice", ref[0], ref[1])
    job = case.job("every-pause", interval=1e-6)
    result = case.run(job)
    compare("writing a checkpoint at every pause", ref[0], (result, arrays(job)),
            checkpoints=result["checkpoints"]["written"],
            save_wall_s_mean=float(np.mean(result["checkpoints"]["save_wall_s"])))
    for f in a.kill:
        job = case.job(f"killed-{f}", interval=0.05)
        case.run(job, kill_at=f)
        ck = a.work / f"ck-killed-{f}"
        scenes = {c.name: (c / "scene.yade.gz").stat().st_size for c in sorted(ck.iterdir())
                  if (c / "manifest.json").exists()}
        result = case.run(job)
        compare("resumed", ref[0], (result, arrays(job)), kill_at=f, resumed_from=result["resumed_from"],
                scene_bytes=scenes)


if __name__ == "__main__":
    main()

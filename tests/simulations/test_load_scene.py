"""yade_common.load_scene makes a stored scene's contacts again without changing its state.

Runs a real ``yade`` child on a small heap of rolling-resistant grains; skipped without yade.
"""

import json
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")

ROOT = Path(__file__).resolve().parents[2]
CHECK = Path(__file__).parent / "yade" / "load_scene_check.py"


def test_load_scene_continues_where_the_file_left(tmp_path):
    out = tmp_path / "result.json"
    proc = subprocess.run(["yade", "-n", "-j", "1", "-x", str(CHECK), str(tmp_path / "heap.yade.gz"), str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(out.read_text())
    kept, lost, new = r["counts"]
    assert r["real"] > 400 and r["with_moment"] > 0.5 * r["real"]   # a packed heap, moments carried
    # every stored contact is made again, bar those opening at the save (overlap <= 0)
    assert lost + new <= 0.01 * r["real"] and kept + lost == r["real"]
    assert r["time_shift"] == 0.0
    # one step after: the same forces, torques and velocities as from a plain O.load, to round-off
    # (measured 3e-14, 7e-12, 3e-10 of the largest value). A zeroed shear force or moment, or one
    # with the wrong sign, is a change of order 1: each carries a share of the forces.
    assert r["force"] < 1e-8 and r["torque"] < 1e-8 and r["velocity"] < 1e-8, r

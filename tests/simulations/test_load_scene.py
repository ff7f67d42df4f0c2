"""yade_common.load_scene makes a stored scene's contacts again without changing its state,
whether the scene is at rest or moving.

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
    result = json.loads(out.read_text())
    for r in (result, result["moving"]):
        kept, lost, new = r["counts"]
        assert r["real"] > 400 and r["with_moment"] > 0.5 * r["real"], r   # packed, moments carried
        # every stored contact is made again, bar those opening at the save (overlap <= 0)
        assert lost + new <= 0.02 * r["real"] and kept + lost == r["real"], r
        assert r["time_shift"] == 0.0
        # one step after: the same forces, torques and velocities as from a plain O.load, to
        # round-off (measured 2e-16, 8e-16, 4e-14 of the largest value settled; 2e-17, 5e-16,
        # 2e-17 moving). A zeroed shear force or moment, or one with the wrong sign, is a change
        # of order 1. A shear force left in the plane of the renewal step instead of the saved
        # one's gave 5e-6, 2e-6, 2e-6 while the grains moved (and 3e-10 in velocity settled).
        assert r["force"] < 1e-10 and r["torque"] < 1e-10 and r["velocity"] < 1e-10, r
    assert result["moving"]["max_speed"] > 0.5     # grains still tumbling at that save (1.2 m/s)
    assert result["max_speed"] < 1e-3              # ... and at rest at this one (4e-5 m/s)

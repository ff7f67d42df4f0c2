"""The scripts turn off ScGeom6D's total rotations (yade_common.sphere_geometry): the contact law
in its incremental form never reads them, so the grains move the same to the bit as with YADE's
default, only faster (bench/README.md, "The contacts' rotations").

Runs a small heap of rolling-resistant grains twice in a real ``yade`` child, one setting each
(tests/simulations/yade/geometry_rotations_check.py), with the law's total form, which does read
them, as the control that the comparison can fail. Skipped without yade.
"""

import json
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")

CHECK = Path(__file__).parent / "yade" / "geometry_rotations_check.py"


def test_the_scripts_geometry_moves_the_grains_as_yades_default_does(tmp_path):
    out = tmp_path / "result.json"
    proc = subprocess.run(["yade", "-n", "-j", "1", "-x", str(CHECK), str(out)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(out.read_text())
    assert r["scripts_update_rotations"] is False and r["yade_default_update_rotations"] is True
    assert r["contacts"] > 100 and r["with_moment"] > 0.5 * r["contacts"], r   # a heap, its moments built
    assert r["same_bits"] and r["bodies_differing"] == 0, r
    assert r["total_form_same_bits"] is False, r

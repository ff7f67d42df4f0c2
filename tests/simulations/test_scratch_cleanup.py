"""A YADE child leaves nothing in /tmp: YADE's own scratch directory (/tmp/yade-XXXXXX, made at
start) is removed when a script importing yade_common exits, as the case scripts do, whether it
ends well or with an error code. Skipped without yade."""

import shutil
import subprocess
from pathlib import Path

import pytest

from simulations.base import SCRIPTS

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")

PROBE = """
import os, sys
sys.path.insert(0, {scripts!r})
import yade_common
scratch = os.path.dirname(O.tmpFilename())
print("SCRATCH", scratch, os.path.isdir(scratch))
sys.stdout.flush()
sys.exit({rc})
"""


@pytest.mark.parametrize("rc", [0, 2])
def test_a_script_leaves_no_scratch_directory(tmp_path, rc):
    probe = tmp_path / "probe.py"
    probe.write_text(PROBE.format(scripts=str(SCRIPTS), rc=rc))
    proc = subprocess.run(["yade", "-n", "-x", str(probe)], capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == rc, proc.stderr[-2000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("SCRATCH"))
    _, scratch, existed = line.split()
    assert existed == "True" and Path(scratch).name.startswith("yade-")  # YADE made it while running
    assert not Path(scratch).exists(), f"{scratch} left behind"

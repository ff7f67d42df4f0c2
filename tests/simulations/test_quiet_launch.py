"""scripts/quiet_launch.py: a YADE child started by simulations.runner.command opens no server and keeps the
launcher's script contract (argv, __name__, exit status, traceback)."""

from __future__ import annotations

import shutil
import subprocess
import time
from pathlib import Path

import pytest

from simulations.runner import QUIET_LAUNCH, child_env, launcher_interpreter
from tests.reliability.common import listening_ports

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")

PROBE = """
import os, sys, time
print("probe", __name__, sys.argv, O.iter, flush=True)
O.bodies.append(sphere((0, 0, 0), 1))
ticks = []
def tick():
    ticks.append(O.iter)
O.engines = O.engines + [PyRunner(command="tick()", iterPeriod=1)]  # looked up in the __main__ module
O.run(5, True)
assert ticks, "the PyRunner found no tick()"
open(sys.argv[1], "w").write("ready")
time.sleep(float(sys.argv[2]))
if sys.argv[3] == "raise":
    raise ValueError("from the probe")
sys.exit(int(sys.argv[3]))
"""


def _quiet(script: Path, *args: str) -> list[str]:
    interpreter, path = launcher_interpreter("yade")
    return [*interpreter, str(QUIET_LAUNCH), path, "-n", "-j", "1", "-x", str(script), *args]


def _ports_while_running(argv: list[str], ready: Path) -> tuple[set[int], subprocess.CompletedProcess]:
    proc = subprocess.Popen(argv, env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not ready.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ready.exists(), proc.communicate()
    ports = listening_ports(proc.pid)
    out, err = proc.communicate(timeout=60)
    return ports, subprocess.CompletedProcess(argv, proc.returncode, out, err)


def test_debians_launcher_is_found_with_its_interpreter():
    interpreter, path = launcher_interpreter("yade")
    assert Path(path).is_absolute() and "python" in Path(interpreter[-1]).name
    assert launcher_interpreter("sh") is None  # not a Python: run as it is
    assert launcher_interpreter("no-such-launcher-here") is None


@pytest.mark.skipif(shutil.which("ss") is None, reason="no ss (iproute2) to list listening sockets")
def test_the_quiet_launch_opens_no_server_where_the_plain_launcher_opens_two(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(PROBE)
    plain, _ = _ports_while_running(["yade", "-n", "-j", "1", "-x", str(probe), str(tmp_path / "a"), "1.5", "0"],
                                    tmp_path / "a")
    assert len(plain) == 2, plain  # the control: the XMLRPC server and the Python prompt
    quiet, done = _ports_while_running(_quiet(probe, str(tmp_path / "b"), "1.5", "0"), tmp_path / "b")
    assert quiet == set()
    assert done.returncode == 0, done.stderr
    assert f"probe __main__ ['{probe}', '{tmp_path / 'b'}', '1.5', '0'] 0" in done.stdout


def test_exit_statuses_and_tracebacks_are_the_launchers(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(PROBE)
    for last, status in (("3", 3), ("raise", 1)):
        ready = tmp_path / f"ready-{last}"
        done = subprocess.run(_quiet(probe, str(ready), "0", last), env=child_env(), capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == status, done.stderr
    assert "ValueError: from the probe" in done.stderr

"""The Fig 2 examples (script and notebook) run against the live stack at small scale and write a PNG."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import nbformat
import pytest
from nbclient import NotebookClient

from simulations import TRIAXIAL
from tests.stack import ROOT, TOKEN

from .conftest import AXIAL_STRAIN_MAX, N_PARTICLES

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def example_env(stack, done_study, tmp_path, monkeypatch) -> dict[str, str]:
    """The examples' settings: same small physics as ``done_study``, so its cases are reused."""
    env = {"GRAINLAB_URL": stack.url, "GRAINLAB_API_TOKEN": TOKEN, "FIG2_PARTICLES": str(N_PARTICLES),
           "FIG2_AXIAL_STRAIN_MAX": str(AXIAL_STRAIN_MAX), "FIG2_OUTPUT": str(tmp_path / "fig2.png"),
           "MPLBACKEND": "Agg"}
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    return env


@pytest.mark.parametrize("name", ["fig2.py", "fig2.ipynb"])
def test_volumetric_axis_states_the_sign_of_the_data(name):
    """The label's sign is the one the triaxial output declares (contraction positive)."""
    signs = re.findall(r"volumetric strain ε_v \(%, (\w+) > 0\)", (ROOT / "examples" / name).read_text())
    assert signs and all(f"{s} positive" in TRIAXIAL.outputs["volumetric_strain"].long_name for s in signs)


def test_script(example_env, tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "examples/fig2.py")], cwd=tmp_path, env=dict(os.environ),
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "peak deviatoric stress" in out.stdout
    assert (tmp_path / "fig2.png").read_bytes().startswith(PNG)


def test_notebook(example_env, tmp_path):
    nb = nbformat.read(ROOT / "examples/fig2.ipynb", as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT / "examples")}}).execute()
    assert (tmp_path / "fig2.png").read_bytes().startswith(PNG)
    printed = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "peak deviatoric stress" in printed

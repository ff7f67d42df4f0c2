"""The README's first steps: where the command is, and the xarray tour run against a live stack."""

from __future__ import annotations

import re
import tomllib

import matplotlib
import xarray as xr

from devkit import synthetic
from tests.stack import ROOT

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

README = (ROOT / "README.md").read_text()


def test_readme_says_where_make_puts_the_command():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert "grainlab" in scripts  # installed into .venv/ by `make` (bin/stack install)
    assert "`.venv/bin/grainlab`" in README and "source .venv/bin/activate" in README


def test_xarray_tour_draws_the_curves_its_comments_say(stack, tmp_path, monkeypatch):
    """Each plotting line of the tour, run on a study sweeping beta_r: as many curves as its comment says."""
    betas = [0.0, 0.2]
    study_id, _ = synthetic.seed_into(stack.env, "readme-tour", {"beta_r": betas})
    block = re.search(r"Open the result with xarray:\n\n```python\n(.*?)```", README, re.S).group(1)
    code = block.replace("http://127.0.0.1:8000", stack.url).replace("/studies/1/", f"/studies/{study_id}/")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    checked = 0
    for line in code.splitlines():
        plt.figure()
        exec(line, namespace)
        comment = line.partition("#")[2]
        if ".plot" in line:
            expected = len(betas) if "one curve per" in comment else 1 if "one curve" in comment else None
            assert expected is not None, f"say how many curves: {line}"
            assert len(plt.gca().lines) == expected, line
            checked += 1
        plt.close("all")
    assert checked >= 2 and isinstance(namespace["ds"], xr.Dataset)
    namespace["ds"].close()

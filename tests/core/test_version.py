"""grainlab_version: the release, plus the commit when the code runs from a git checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from core import __version__

ROOT = Path(__file__).resolve().parents[2]
PRINT = "from core.version import grainlab_version as v; print(v())"


def version_of(code_root: Path, path: str | None = None) -> str:
    """grainlab_version() as a fresh process importing ``core`` from ``code_root`` computes it."""
    env = {**os.environ, "PYTHONPATH": str(code_root)}
    if path is not None:
        env["PATH"] = path
    return subprocess.run([sys.executable, "-c", PRINT], cwd=code_root, env=env, capture_output=True,
                          text=True, check=True).stdout.strip()


def git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
                          capture_output=True, text=True, check=True).stdout.strip()


@pytest.fixture
def copy(tmp_path) -> Path:
    """The core package alone, in a folder that is no checkout."""
    shutil.copytree(ROOT / "core", tmp_path / "core", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def test_outside_a_checkout_it_is_the_release(copy):
    assert version_of(copy) == __version__


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_a_checkout_adds_its_commit_and_whether_tracked_files_changed(copy):
    git(copy, "init", "-q")
    git(copy, "add", "core")
    git(copy, "commit", "-q", "-m", "one")
    sha = git(copy, "rev-parse", "--short=7", "HEAD")
    assert version_of(copy) == f"{__version__}+g{sha}"
    (copy / "untracked.txt").write_text("not part of the code")
    assert version_of(copy) == f"{__version__}+g{sha}"
    with (copy / "core" / "__init__.py").open("a") as f:
        f.write("# an edit\n")
    assert version_of(copy) == f"{__version__}+g{sha}.dirty"
    # without git on PATH (a minimal image), or refused by git: the release, no error
    assert version_of(copy, path=str(copy)) == __version__
    (copy / ".git" / "HEAD").write_text("not a ref\n")
    assert version_of(copy) == __version__

"""grainlab's version as the files it writes record it: the release, and the commit when run from a checkout."""

from __future__ import annotations

import os
import subprocess
from functools import cache
from pathlib import Path

from . import __version__

ROOT = Path(__file__).resolve().parent.parent


@cache
def grainlab_version() -> str:
    """``0.1.0`` when installed; ``0.1.0+g<short sha>`` from a git checkout, ``.dirty`` appended when
    tracked files differ from that commit. Computed once per process; never raises (no git, no
    checkout, a checkout git refuses: the plain release)."""
    if not (ROOT / ".git").exists():  # a directory, or a file in a worktree
        return __version__
    # the checkout this file is in, whatever repository a caller's GIT_DIR names, and never one around
    # it (a broken .git would otherwise let git find an enclosing repository)
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}
    env["GIT_CEILING_DIRECTORIES"] = str(ROOT.parent)
    try:
        described = subprocess.run(
            # --exclude=*: no tag is taken as a base, so the output is the commit (and -dirty)
            ["git", "-C", str(ROOT), "describe", "--always", "--abbrev=7", "--dirty", "--exclude=*"],
            capture_output=True, text=True, timeout=10, env=env, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return __version__
    sha, _, dirty = described.partition("-")
    if not sha:
        return __version__
    return f"{__version__}+g{sha}" + (".dirty" if dirty else "")

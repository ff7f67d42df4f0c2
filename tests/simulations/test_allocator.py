"""The YADE children run on jemalloc (runner.child_env preloads Debian's libjemalloc2): faster
than glibc's malloc for YADE's many small objects, and the same case (bench/README.md, "The
children's allocator"). `GRAINLAB_YADE_ALLOCATOR=system` keeps glibc's.

Each case runs the real script in a real ``yade`` child with the service's environment and
with LD_PRELOAD emptied; the timing file says which malloc the child had loaded (from its own
/proc/self/maps). Skipped without yade.
"""

import shutil

import numpy as np
import pytest
from pydantic import ValidationError

from core.config import Settings
from simulations.runner import allocator_library, child_env

from .direct import run_timed

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")

GLIBC = {"LD_PRELOAD": ""}


def run(kind, params, work, env, **kw):
    arrays, phases = run_timed(kind, params, work, env, **kw)
    return arrays, {p["allocator"] for p in phases}


def test_the_allocator_setting_reaches_the_childs_environment(monkeypatch):
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    assert allocator_library("jemalloc") is not None, "libjemalloc2 is installed by bin/stack install"
    assert child_env(1)["LD_PRELOAD"] == allocator_library("jemalloc")
    assert "LD_PRELOAD" not in child_env(1, "system")
    # a preload of the user's own is kept, after ours
    monkeypatch.setenv("LD_PRELOAD", "libmine.so")
    assert child_env(1)["LD_PRELOAD"].split() == [allocator_library("jemalloc"), "libmine.so"]
    with pytest.raises(ValidationError, match="yade_allocator"):
        Settings(yade_allocator="tcmalloc")


def test_a_triaxial_case_is_the_same_case_on_either_allocator(tmp_path):
    params = {"n_particles": 300, "axial_strain_max": 0.02, "beta_r": 0.2}
    fast, fast_malloc = run("triaxial", params, tmp_path, {})
    slow, slow_malloc = run("triaxial", params, tmp_path, GLIBC)
    # every phase (the preparation, the shear from the file it saved) on the one asked for
    assert fast_malloc == {"jemalloc"} and slow_malloc == {"system"}
    assert fast.keys() == slow.keys() and len(fast["axial_strain"]) > 10
    for name in fast:
        assert np.array_equal(fast[name], slow[name], equal_nan=True), name

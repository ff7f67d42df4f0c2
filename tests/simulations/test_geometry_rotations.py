"""The scripts turn off ScGeom6D's total rotations (yade_common.GEOM_ROTATIONS): the contact law
in its incremental form never reads them, so a case gives the same figures to the bit as with
YADE's default, only faster (bench/README.md, "The contacts' rotations").

Each case runs the real script in a real ``yade`` child twice, as the scripts are and with
GRAINLAB_GEOM_ROTATIONS=1; the timing file says which setting the functor had. Skipped without yade.
"""

import shutil

import numpy as np
import pytest

from devkit.direct import run_direct

from .direct import run_timed

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")

YADE_DEFAULT = {"GRAINLAB_GEOM_ROTATIONS": "1"}


def run(kind, params, work, env, **kw):
    arrays, phases = run_timed(kind, params, work, env, **kw)
    return arrays, {p["phase"]: p["geometry_rotations"] for p in phases}


def assert_same(a, b):
    assert a.keys() == b.keys() and min(len(v) for v in a.values()) > 10
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_impact_case_is_the_same_to_the_bit_without_the_total_rotations(tmp_path):
    base = {"layer_size_m": [2.0, 2.0, 0.9], "duration_s": 0.02, "projectile_radius_m": 0.3, "beta_r": 0.2}
    layer = tmp_path / "layer.yade.gz"
    run_direct("impact", base, tmp_path, mode="prepare", specimen=layer)
    fast, fast_flags = run("impact", base, tmp_path, {}, specimen=layer)
    slow, slow_flags = run("impact", base, tmp_path, YADE_DEFAULT, specimen=layer)
    # the layer was saved with the scripts' engines; loading it sets the switch either way
    assert fast_flags == {"impact": [False]} and slow_flags == {"impact": [True]}
    assert np.ptp(fast["strain_energy"]) > 0 and np.max(np.abs(fast["projectile_force_z"])) > 0
    assert_same(fast, slow)


def test_triaxial_case_is_the_same_to_the_bit_without_the_total_rotations(tmp_path):
    params = {"n_particles": 300, "axial_strain_max": 0.02, "beta_r": 0.2}
    fast, fast_flags = run("triaxial", params, tmp_path, {})
    slow, slow_flags = run("triaxial", params, tmp_path, YADE_DEFAULT)
    # every phase (the specimen's preparation, the shear from the file it saved)
    assert len(fast_flags) >= 2 and fast_flags.keys() == slow_flags.keys()
    assert all(v == [False] for v in fast_flags.values()) and all(v == [True] for v in slow_flags.values())
    assert_same(fast, slow)

"""impact_renewal_steps makes an impact's contacts again during the case
(yade_common.run_renewing with the contact ledger's pass before each renewal and its new
references after): the same case to round-off, the same energy lost with opening contacts.

Runs the real script in a real ``yade`` child twice from one layer; skipped without yade.
"""

import shutil

import numpy as np
import pytest

from devkit.direct import run_direct

from .direct import run_timed

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")


def run(params, work, layer):
    arrays, (phase,) = run_timed("impact", params, work, {}, specimen=layer)
    return arrays, phase["renewals"]


def test_impact_renewed_every_few_steps_is_the_same_case(tmp_path):
    params = {"layer_size_m": [2.0, 2.0, 0.9], "duration_s": 0.03, "projectile_radius_m": 0.3, "beta_r": 0.2}
    layer = tmp_path / "layer.yade.gz"
    run_direct("impact", params, tmp_path, mode="prepare", specimen=layer)
    plain, none = run(params, tmp_path, layer)
    renewed, count = run({**params, "impact_renewal_steps": 50}, tmp_path, layer)
    assert none == 0 and count >= 5
    # the same records at the same times: a renewal takes no simulated time
    assert np.array_equal(plain["time"], renewed["time"])
    scale = {"projectile_force_z": np.max(np.abs(plain["projectile_force_z"])),
             "bottom_force_z": np.max(np.abs(plain["bottom_force_z"])),
             "projectile_penetration": np.max(np.abs(plain["projectile_penetration"]))}
    assert min(scale.values()) > 0
    for name, s in scale.items():
        # round-off (measured 4e-14 of the largest value); a lost shear force or moment is of order 1
        assert np.max(np.abs(plain[name] - renewed[name])) < 1e-10 * s, name
    # the energy lost with opening contacts, at the end: measured +0.06 % (the passes before the
    # renewals miss fewer short contacts). Counting every renewed contact as opened gave 3.2x;
    # forgetting the contacts a renewal does not make again (their overlap gone), -1 %
    lost_a, lost_b = plain["contact_opening_bending_loss"][-1], renewed["contact_opening_bending_loss"][-1]
    assert lost_a > 0 and abs(lost_b - lost_a) < 0.005 * lost_a, (lost_a, lost_b)

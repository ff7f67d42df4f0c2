"""Physics checks of the impact YADE script against Zhang et al. (2014), section 4.

Each run is the real script in a real ``yade`` child::

    yade -n -j 1 -x simulations/scripts/impact.py job.json

One layer (LAYER_M, about 2,700 particles of the paper's size, instead of the
paper's 20 × 20 × 3.89 m and 200,000) is deposited once by a module fixture and
shared by the three impact cases, as the service shares it. The layer is
shallow (1.2 m instead of 3.89 m) and narrow, so the bands below hold at that
scale; each test says its margin and why. Impact damping is 0 (the default),
as the paper's energy terms suggest. Runtime about 2-3 minutes on one core.

Skipped when ``yade`` is not installed. Marked ``physics``.
"""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytestmark = [
    pytest.mark.physics,
    pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed"),
]

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "simulations" / "scripts" / "impact.py"
LAYER_M = [4.0, 4.0, 1.2]
DURATION_S = 1.0
TIMEOUT_S = 900
G = 9.81


def params(**over):
    """The paper's Table 1 law, R_b = 0.5 m, the test layer."""
    p = {
        "seed": 1, "mean_radius_m": 0.1, "radius_spread": 0.25, "particle_density_kg_m3": 2600.0,
        "normal_modulus_mpa": 100.0, "stiffness_ratio": 0.3, "friction_angle_deg": 45.0,
        "beta_r": 0.2, "rolling_law": "paper", "damping": 0.0, "layer_size_m": LAYER_M,
        "projectile_radius_m": 0.5, "impact_velocity_m_s": 20.0, "projectile_density_kg_m3": 2600.0,
        "duration_s": DURATION_S, "deposition_method": "accelerated", "deposition_damping": 0.7,
        "record_interval_s": 5e-4,
    }
    p.update(over)
    return p


def run_job(workdir, p, mode, layer):
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    job = {"kind": "impact", "params": p, "specimen_path": str(layer), "mode": mode,
           "output_dir": str(workdir)}
    jf = workdir / "job.json"
    jf.write_text(json.dumps(job))
    proc = subprocess.run(["yade", "-n", "-j", "1", "-x", str(SCRIPT), str(jf)], cwd=str(ROOT),
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert proc.returncode == 0, "yade failed (rc %s):\n%s" % (proc.returncode, proc.stderr[-3000:])
    out = {"stdout": proc.stdout}
    if mode == "run":
        with np.load(workdir / "result.npz") as z:
            out["arrays"] = {k: z[k].copy() for k in z.files}
        out["result"] = json.loads((workdir / "result.json").read_text())
        out["attrs"] = out["result"]["attrs"]
    else:
        out["layer"] = json.loads((workdir / "specimen.json").read_text())
    return out


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("impact")


@pytest.fixture(scope="module")
def layer(work):
    path = work / "layer.yade.gz"
    out = run_job(work / "prepare", params(), "prepare", path)
    out["path"] = path
    return out


@pytest.fixture(scope="module")
def runs(work, layer):
    cases = {"v20_b02": params(), "v10_b02": params(impact_velocity_m_s=10.0),
             "v20_b0": params(beta_r=0.0)}
    return {name: run_job(work / name, p, "run", layer["path"]) for name, p in cases.items()}


def test_layer_is_dense_and_at_rest(layer):
    info = layer["layer"]
    # a frictionless deposit: porosity 0.36-0.37 inside, looser along the walls;
    # the paper's 1605 kg/m³ at 2600 kg/m³ is porosity 0.383
    assert 0.33 < info["inner_porosity"] < 0.40, info["inner_porosity"]
    assert 0.33 < info["porosity"] < 0.42, info["porosity"]
    # at rest under gravity: the bottom carries the weight (walls are smooth), 1 %
    assert abs(info["static_bottom_force_n"] / info["layer_weight_n"] - 1.0) < 0.01
    # trimmed to the requested depth, within one particle radius
    assert abs(info["layer_depth_m"] - LAYER_M[2]) < 0.1
    assert 2000 < info["particle_count"] < 3500
    assert info["smaller_than_paper"] is True


def test_outputs_and_record_spacing(runs):
    for name, out in runs.items():
        a = out["arrays"]
        for var in ("time", "projectile_force_z", "projectile_velocity_z", "projectile_penetration",
                    "bottom_force_z", "layer_kinetic_energy", "dissipated_energy",
                    "energy_balance_error"):
            assert var in a and np.all(np.isfinite(a[var])), (name, var)
        # the issue asks for <= 0.5 ms between records (a 14 ms rise resolved)
        assert np.max(np.diff(a["time"])) <= 5e-4 + 1e-12
        # first record one step after release: still about -V0 (contact force tiny)
        v0 = (2 * out["attrs"]["projectile_kinetic_energy_at_release"]
              / out["attrs"]["projectile_mass"]) ** 0.5
        assert a["projectile_velocity_z"][0] == pytest.approx(-v0, rel=1e-2)
        assert out["attrs"]["final_penetration"] == pytest.approx(a["projectile_penetration"][-1])


def test_max_projectile_force_grows_with_velocity(runs):
    f20 = runs["v20_b02"]["attrs"]["max_projectile_force"]
    f10 = runs["v10_b02"]["attrs"]["max_projectile_force"]
    # "proportional" is 2; Table 2 itself gives 2.45 (beta_r = 0.2) and 2.79 (0).
    # Measured 2.1 on a 3 x 3 x 1 m layer, 2.94 on this one (a peak of a
    # grain-scale noisy signal, the rigid bottom 1.2 m below): band 1.6-3.3
    assert 1.6 < f20 / f10 < 3.3, (f20, f10)
    # order of magnitude of Table 2 (0.73 and 1.79 MN): within a factor 2
    assert 0.36e6 < f10 < 1.5e6 and 0.9e6 < f20 < 3.6e6


def test_rolling_resistance_reduces_penetration(runs):
    with_r, without = runs["v20_b02"]["attrs"], runs["v20_b0"]["attrs"]
    # paper: 0.28 m (first impact) vs 0.77 m; here the rigid bottom 1.2 m below
    # limits both; measured 1.3x (1 m layer) and 1.6x (this layer): require 10 %
    assert without["max_penetration"] > 1.1 * with_r["max_penetration"]
    # F_boul "slightly smaller" without rolling (paper: 1757 vs 1786 kN, 2 %);
    # measured 3-8 % smaller at this scale: require "not larger" within 2 %
    assert without["max_projectile_force"] < 1.02 * with_r["max_projectile_force"]


def test_bottom_force_exceeds_and_lags_projectile_force(runs):
    for name in ("v20_b02", "v10_b02", "v20_b0"):
        a = runs[name]["attrs"]
        # paper: about 3x; measured about 2.1x on a 1 m layer without damping
        # (with damping 0.2 the ratio falls to ~0.15, see IMPACT.md)
        assert 1.2 < a["bottom_to_projectile_force_ratio"] < 5.0, (name, a)
        # paper: 18 ms for 3.89 m (210 m/s); 1.2 m at 150-400 m/s is 3-8 ms
        assert 0.002 < a["bottom_force_lag"] < 0.012, (name, a["bottom_force_lag"])
        assert a["time_of_max_bottom_force_increase"] > a["projectile_force_onset_time"]


def test_impulse_balance(runs):
    for name, out in runs.items():
        a = out["attrs"]
        # every-step sum: exact bookkeeping of Newton's update when damping = 0
        assert abs(a["impulse_balance_error"]) < 1e-9, (name, a["impulse_balance_error"])
        # from the 0.5 ms records (trapezoid): the "within a few percent";
        # measured < 0.1 %, require 2 %
        assert abs(a["impulse_balance_error_records"]) < 0.02, (name, a)


def test_energy_balance_without_rolling(runs):
    a = runs["v20_b0"]["attrs"]
    # measured -9 %: YADE's sliding dissipation (slip x final shear force) under-counts
    # the elastic shear energy released when a contact unloads in large steps; with
    # friction 0 the same balance closes to 0.2 % (IMPACT.md). Require 15 %.
    assert a["max_abs_energy_balance_error"] < 0.15, a["max_abs_energy_balance_error"]
    # energy is lost, never created
    assert np.max(runs["v20_b0"]["arrays"]["energy_balance_error"]) < 0.01


def test_energy_balance_with_rolling_loses_bending_energy(runs):
    e = runs["v20_b02"]["arrays"]["energy_balance_error"]
    # measured -25 to -36 %: the paper's rolling spring has no threshold, and the
    # bending energy stored in a contact vanishes when the contact opens; no term
    # of E collects it. Not "small" as in the paper's Fig 5f: reported, bounded here.
    assert np.max(e) < 0.01 and np.min(e) > -0.5, (np.min(e), np.max(e))


@pytest.mark.xfail(reason="paper's Fig 5f (Ē small) not met with rolling resistance: bending "
                          "energy of opening contacts is lost (IMPACT.md)", strict=False)
def test_paper_energy_balance_small_with_rolling(runs):
    assert runs["v20_b02"]["attrs"]["max_abs_energy_balance_error"] < 0.1

"""Physics checks of the impact YADE script against Zhang et al. (2014), section 4.

Each run is the real script in a real ``yade`` child::

    yade -n -j 1 -x simulations/scripts/impact.py job.json

One layer (LAYER_M, about 2,500 particles of the paper's size, instead of the
paper's 20 × 20 × 3.89 m and 200,000) is made once ('packed', the default) by a
module fixture and shared by the three impact cases, as the service shares it (the
rolling-resistance claims also use four more layers, OTHER_SEEDS). The layer is
shallow (1.2 m instead of 3.89 m) and narrow, so the bands below hold at that
scale; each test says its margin and why. Impact damping is 0 (the default),
as the paper's energy terms suggest. The runs go two at a time (parallel.Jobs): ten
layers (about 30 s each), seed 1's cases (0.5 s impacts, 15-30 s each) and the other
seeds' pairs without the fine phase (about 6 s each), in 3-4 minutes on two cores.

Skipped when ``yade`` is not installed. Marked ``physics``.
"""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from simulations import IMPACT
from simulations.runner import write_job

from .parallel import Jobs

pytestmark = [
    pytest.mark.physics,
    pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed"),
    # the rolling-resistance test waits for nine more layers and their runs: 5x its CPU time
    # (tests/README.md); a hung child is stopped sooner, at TIMEOUT_S
    pytest.mark.timeout(3000),
]

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "simulations" / "scripts" / "impact.py"
LAYER_M = [4.0, 4.0, 1.2]
DURATION_S = 0.5
TIMEOUT_S = 600   # one child, a layer the longest: over 10x its CPU time, waiting for a core included
G = 9.81


def params(**over):
    """The paper's Table 1 law, R_b = 0.5 m, the test layer."""
    p = {
        "seed": 1, "mean_radius_m": 0.1, "radius_spread": 0.25, "particle_density_kg_m3": 2600.0,
        "normal_modulus_mpa": 100.0, "stiffness_ratio": 0.3, "friction_angle_deg": 45.0,
        "beta_r": 0.2, "rolling_law": "paper", "damping": 0.0, "layer_size_m": LAYER_M,
        "projectile_radius_m": 0.5, "impact_velocity_m_s": 20.0, "projectile_density_kg_m3": 2600.0,
        "duration_s": DURATION_S, "deposition_method": "packed", "deposition_damping": 0.7,
        "record_interval_s": 5e-4,
    }
    p.update(over)
    return p


def run_job(workdir, p, mode, layer):
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    jf = write_job(kind=IMPACT, params=p, mode=mode, specimen_path=Path(layer), output_dir=workdir)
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


# The rolling-resistance claims are checked on OTHER_SEEDS' layers too: on a layer this small
# the projectile's course depends on the grains it meets. Without rolling resistance it went
# 1.04-2.1x as deep as with it on the layers of seeds 1-3, and which seed gave what changed
# with the preparation's path (2.1 / 1.04 / 1.9x, then 1.04 / 1.40 / 1.80x once the contact
# renewal became exact): three layers were too few for a mean. Five were too few as well:
# the mean ratio of the largest penetrations over seeds 1-5 and 6-10 was 1.64 and 1.32 with
# the deposition's time step capped at half the P-wave step, 1.40 and 1.51 at the P-wave
# step (2026-12-13), so ten.
OTHER_SEEDS = tuple(range(2, 11))
# Their impacts run without the fine phase (fine_phase_s 0: the stable time step from release,
# 2.4x fewer steps): the fine phase is there for the energy balance (IMPACT.md, "Time step"),
# which is checked on seed 1's runs only; the penetrations and the peaks do not need it.
OTHER_SEEDS_FINE_PHASE_S = 0.0


@pytest.fixture(scope="module")
def jobs(work):
    """Every YADE run of the module, queued two at a time (parallel.Jobs) at the first test
    that needs one: each seed's layer, then that layer's impact cases (futures)."""
    q = Jobs()
    cases = {1: {"v20_b02": params(), "v10_b02": params(impact_velocity_m_s=10.0),
                 "v20_b0": params(beta_r=0.0), "v20_b02_fine02": params(fine_phase_s=0.02)}}
    for seed in OTHER_SEEDS:
        cases[seed] = {"v20_b02": params(seed=seed, fine_phase_s=OTHER_SEEDS_FINE_PHASE_S),
                       "v20_b0": params(seed=seed, beta_r=0.0, fine_phase_s=OTHER_SEEDS_FINE_PHASE_S)}
    layers, runs = {}, {}
    accelerated = None
    for seed, named in cases.items():
        d = work / ("seed%d" % seed)
        path = d / "layer.yade.gz"
        layers[seed] = q.submit(prepare_layer, d / "prepare", params(seed=seed), path)
        if accelerated is None:   # beside seed 1's layer: its test then waits for two runs, not all
            accelerated = q.submit(run_job, work / "accelerated", params(deposition_method="accelerated"),
                                   "prepare", work / "accelerated.yade.gz")
        runs[seed] = {name: q.submit(run_job, d / name, p, "run", path, after=layers[seed])
                      for name, p in named.items()}
    yield {"layers": layers, "runs": runs, "accelerated": accelerated}
    q.close()


def prepare_layer(workdir, p, path):
    return dict(run_job(workdir, p, "prepare", path), path=path)


@pytest.fixture(scope="module")
def layer(jobs):
    return jobs["layers"][1].result()


@pytest.fixture(scope="module")
def runs(jobs):
    return {name: f.result() for name, f in jobs["runs"][1].items() if name != "v20_b02_fine02"}


@pytest.fixture(scope="module")
def short_fine(jobs):
    return jobs["runs"][1]["v20_b02_fine02"].result()


@pytest.fixture(scope="module")
def pairs(jobs):
    """(with rolling, without) impact pairs at 20 m/s, one per layer."""
    return [(r["v20_b02"].result(), r["v20_b0"].result()) for r in jobs["runs"].values()]


def test_layer_has_the_papers_density_and_is_at_rest(layer):
    """The default 'packed' layer (a periodic random dense packing tiled over
    the layer, settled under g): the paper's 1605 kg/m³ is porosity 0.383 at
    2600 kg/m³; randomPeriPack's packings at 0.1 rad come out at 0.38-0.39,
    so the inner porosity must be within 0.015 of the paper's."""
    info = layer["layer"]
    assert info["deposition_method"] == "packed" and info["pack_cell_particles"] > 1000
    assert abs(info["inner_porosity"] - 0.383) < 0.015, info["inner_porosity"]
    # looser along the walls, where the tiling was cut
    assert 0.38 < info["porosity"] < 0.45, info["porosity"]
    # at rest under gravity: the bottom carries the weight (walls are smooth), 1 %
    assert abs(info["static_bottom_force_n"] / info["layer_weight_n"] - 1.0) < 0.01
    # trimmed to the requested depth, within one particle radius
    assert info["particles_trimmed"] > 0 and not info["warnings"], info["warnings"]
    assert abs(info["layer_depth_m"] - LAYER_M[2]) < 0.1, info["layer_depth_m"]
    assert 2000 < info["particle_count"] < 3500
    assert info["smaller_than_paper"] is True


def test_layer_progress_climbs_through_the_fall_and_the_settling(layer):
    """The bar a user watches: up to 60 % through the fall, the rest through the settling.
    A tiled packing hardly comes down from its height, so the height alone left the bar at
    28 % for the whole fall on this layer, and it showed 100 % for the whole settling."""
    lines = [json.loads(line.split(" ", 1)[1]) for line in layer["stdout"].splitlines()
             if line.startswith("GRAINLAB_PROGRESS ")]
    fractions = [d["fraction"] for d in lines]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    fall = [d["fraction"] for d in lines if d["stage"] == "fall"]
    settle = [d["fraction"] for d in lines if d["stage"] == "settle"]
    assert len(fall) >= 3 and len(settle) >= 3, lines
    assert 0.4 < fall[-1] <= 0.6, fall
    # not at 100 % before the layer is at rest
    assert all(0.6 <= f < 1.0 for f in settle), settle


def test_accelerated_deposit_is_denser_and_at_rest(jobs):
    """The frictionless 'accelerated' deposit: porosity 0.36-0.37 inside,
    denser than the paper's 0.383, at rest and trimmed to the depth."""
    info = jobs["accelerated"].result()["layer"]
    assert 0.33 < info["inner_porosity"] < 0.38, info["inner_porosity"]
    assert abs(info["static_bottom_force_n"] / info["layer_weight_n"] - 1.0) < 0.01
    assert abs(info["layer_depth_m"] - LAYER_M[2]) < 0.1, info["layer_depth_m"]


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


def test_fine_phase_length_is_a_parameter(runs, short_fine):
    """fine_phase_s ends the fine time step sooner: the run is the same until then (the
    peak force, at about 8 ms, to round-off), then takes fewer steps for the same 0.5 s."""
    a, s = runs["v20_b02"]["attrs"], short_fine["attrs"]
    assert (a["fine_time_step_duration_s"], s["fine_time_step_duration_s"]) == (0.1, 0.02)
    assert s["time_of_max_projectile_force"] < 0.02
    assert s["max_projectile_force"] == pytest.approx(a["max_projectile_force"], rel=1e-9)
    # the fine step is 0.12 of the stable one: 0.08 s less of it saves most of its steps
    assert s["impact_iterations"] < 0.8 * a["impact_iterations"], (s["impact_iterations"], a["impact_iterations"])
    assert np.max(np.diff(short_fine["arrays"]["time"])) <= 5e-4 + 1e-12


def test_max_projectile_force_grows_with_velocity(runs):
    f20 = runs["v20_b02"]["attrs"]["max_projectile_force"]
    f10 = runs["v10_b02"]["attrs"]["max_projectile_force"]
    # "proportional" is 2; Table 2 itself gives 2.45 (beta_r = 0.2) and 2.79 (0).
    # Measured 2.1 on a 3 x 3 x 1 m layer, 2.94 on this one (a peak of a
    # grain-scale noisy signal, the rigid bottom 1.2 m below): band 1.6-3.3
    assert 1.6 < f20 / f10 < 3.3, (f20, f10)
    # order of magnitude of Table 2 (0.73 and 1.79 MN): within a factor 2
    assert 0.36e6 < f10 < 1.5e6 and 0.9e6 < f20 < 3.6e6


def test_rolling_resistance_reduces_penetration(pairs):
    # paper (Fig 5b, c): with rolling resistance the projectile rebounds (first impact
    # 0.28 m); without it it keeps going down (0.77 m at rest). Measured on ten packed test
    # layers (seeds 1-10, 2026-12-13): 0.20-0.27 m then a rebound on every one, against
    # 0.21-0.58 m without rolling, with a rebound on 3 of them (2 of 10 with the
    # deposition's old time step). Seeds 2-10 without the fine phase (2026-12-14): 0.20-0.27 m
    # and a rebound on every one, against 0.21-0.62 m, a rebound on 3.
    def rebound(out):
        z = out["arrays"]["projectile_penetration"]
        return -float(np.min(z[int(np.argmax(z)):]))

    def sinks(out):   # no rebound: Z at the end within 10 % of its maximum
        return out["attrs"]["final_penetration"] > 0.9 * float(np.max(out["arrays"]["projectile_penetration"]))

    def mean(attrs, key):
        return float(np.mean([a[key] for a in attrs]))

    aw = [w["attrs"] for w, _ in pairs]
    a0 = [o["attrs"] for _, o in pairs]
    # with rolling, on every layer: it leaves the layer again (climbs above its first
    # maximum by > 0.1 m)
    for w, _ in pairs:
        assert rebound(w) + w["attrs"]["max_penetration"] > 0.1, rebound(w)
    # without rolling: no rebound on most layers
    assert sum(sinks(o) for _, o in pairs) > len(pairs) / 2, [a["final_penetration"] for a in a0]
    # deeper without rolling: paper 0.77 vs 0.33 m (2.3x); never shallower by more than 5 %
    # on any one layer, and 1.25x on the mean of the ten (measured 1.45x, and 1.48x with the
    # deposition's old time step; the means of five layers gave 1.32-1.64x; 1.52x with seeds
    # 2-10 run without the fine phase, the closest layer 1.026x against 1.028x with it)
    for w, o in zip(aw, a0):
        assert o["max_penetration"] > 0.95 * w["max_penetration"], (o["max_penetration"], w["max_penetration"])
    assert mean(a0, "max_penetration") > 1.25 * mean(aw, "max_penetration")
    assert mean(a0, "final_penetration") > mean(aw, "final_penetration") + 0.1


def paired_change(pairs, key):
    """Per layer, (without rolling) / (with rolling) - 1 of `key`; their mean and standard error."""
    d = np.array([o["attrs"][key] / w["attrs"][key] - 1 for w, o in pairs])
    return d, float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d)))


def test_projectile_force_smaller_without_rolling_resistance(pairs):
    # Paper (Table 2, test 3): F_boul "slightly smaller" without rolling, 1757 vs 1786 kN (-1.6 %).
    # Each layer's pair shares the layer, so the change is paired; the ordering is taken as
    # established when the mean over the ten layers lies more than two standard errors below 0.
    d, m, se = paired_change(pairs, "max_projectile_force")
    print("max F_boul without/with rolling - 1, per layer:", np.round(d, 4), "mean %.4f, s.e. %.4f" % (m, se))
    assert m + 2 * se < 0, (m, se, d)


@pytest.mark.xfail(strict=True, reason="on the 1.2 m test layer the ten layers' mean change is above zero "
                   "(simulations/IMPACT.md, 'Results at small scale'): the paper's ordering is not "
                   "reproduced at this depth; validation/impact.py checks it at the paper's depth")
def test_bottom_force_smaller_without_rolling_resistance(pairs):
    # Paper (Table 2, test 3): max ΔF_bot smaller without rolling, 5537 vs 5736 kN (-3.5 %). The
    # same criterion as for F_boul: the mean paired change more than two standard errors below 0.
    d, m, se = paired_change(pairs, "max_bottom_force_increase")
    print("max ΔF_bot without/with rolling - 1, per layer:", np.round(d, 4), "mean %.4f, s.e. %.4f" % (m, se))
    assert m + 2 * se < 0, (m, se, d)


def test_bottom_force_exceeds_and_lags_projectile_force(runs):
    for name in ("v20_b02", "v10_b02", "v20_b0"):
        a = runs[name]["attrs"]
        # paper: about 3x at 3.89 m deep; measured about 2.1x on this 1.2 m layer without damping
        # (1.61 with damping 0.2, IMPACT.md "Damping"): the depth sets it, so only "the bottom
        # sees more than the projectile" is checked here, below the paper's own 3.15-4.24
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
    e = runs["v20_b0"]["arrays"]["energy_balance_error"]
    # What is left is YADE's sliding dissipation, counted as slip x final shear force,
    # which misses ½|F_trial - F|²/ks at each slipping step: first order in dt. Measured
    # on this layer (test 3, 0.3 s): -7.6 %, -4.4 %, -2.2 % with the impact's first
    # 0.1 s at dt x 1, ½, ¼ (linear, about -0.5 % at dt -> 0); the script runs it at ¼.
    # With friction 0 the same balance closes to 0.2 % (IMPACT.md). Require 5 %.
    assert a["max_abs_energy_balance_error"] < 0.05, a["max_abs_energy_balance_error"]
    # energy is lost, never created (the 1 % allows for the leapfrog's oscillation)
    assert np.max(e) < 0.01
    # no rolling stiffness: nothing for the contact ledger to count
    assert a["final_contact_opening_bending_loss"] == 0.0


def test_energy_balance_with_rolling(runs):
    """Fig 5f: Ē small with rolling resistance too.

    The paper's rolling spring has no threshold, so the bending energy ½|M|²/kr stored in
    a contact vanishes with it when the contact opens. The script's contact ledger counts
    it as dissipated (IMPACT.md, "Energy"). Without the ledger Ē reached -25 to -36 %.
    Measured with it, test 3 on this layer: -2.7 % (a pass every 1.5 ms, each opened
    contact's moment read at its last step; it misses the contacts that start and end
    between two passes).
    """
    out = runs["v20_b02"]
    a, e = out["attrs"], out["arrays"]["energy_balance_error"]
    assert a["max_abs_energy_balance_error"] < 0.05, a["max_abs_energy_balance_error"]
    assert np.max(e) < 0.01
    # the ledger is not idle: the bending energy of opened contacts is a large share of
    # the projectile's 272 kJ (measured 23-25 % on the five layers), friction the largest
    e0 = a["initial_total_energy"]
    assert 0.05 < a["final_contact_opening_bending_loss"] / e0 < 0.4, a["final_contact_opening_bending_loss"]
    assert a["final_friction_dissipation"] > a["final_contact_opening_bending_loss"]
    assert a["final_damping_dissipation"] == 0.0

"""Physics checks of the triaxial YADE script against Zhang et al. (2014).

Each test runs the real script in a real ``yade`` child::

    yade -n -j 1 -x simulations/scripts/triaxial.py job.json

The specimens are small (N_TEST particles instead of the paper's 10000), so
the bands below hold at that scale. The comments give the margin and why.
The runs are shared by module-scoped fixtures and go two at a time
(parallel.Jobs). Runtime is about 1.5-2 min of one core's work.

Skipped when ``yade`` is not installed. Marked ``physics``.
"""

import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from simulations import TRIAXIAL
from simulations.runner import write_job

from .parallel import Jobs

pytestmark = [
    pytest.mark.physics,
    pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed"),
]

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "simulations" / "scripts" / "triaxial.py"

N_TEST = 1000
STRAIN_MAX = 0.08  # beyond the beta_r=0.2 peak (~5 %), enough to see softening
TIMEOUT_S = 600

ARRAYS = ("axial_strain", "deviatoric_stress", "volumetric_strain", "mean_stress",
          "porosity", "coordination_number", "inertial_number", "unbalanced_force")


def paper_params(**over):
    """The paper's Table 1 values and the service defaults, as a plain dict."""
    p = {
        "n_particles": N_TEST, "seed": 1, "mean_radius_m": 0.1, "radius_spread": 0.25,
        "particle_density_kg_m3": 2600.0, "normal_modulus_mpa": 100.0,
        "stiffness_ratio": 0.3, "friction_angle_deg": 45.0, "beta_r": 0.2,
        "confining_pressure_kpa": 99.0, "target_porosity": 0.373,
        "axial_strain_max": STRAIN_MAX, "inertial_number": 1e-3, "damping": 0.2,
        "rolling_law": "paper",
    }
    p.update(over)
    # 1:2:1 box (y axial) holding N particles of mean_radius_m at target porosity
    n, r, z = p["n_particles"], p["mean_radius_m"], p["radius_spread"]
    a = (n * 4 / 3 * math.pi * r ** 3 * (1 + z * z) / (1 - p["target_porosity"]) / 2) ** (1 / 3)
    p.setdefault("sample_size_m", [a, 2 * a, a])
    return p


def run_job(workdir, params, mode, specimen):
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    jf = write_job(kind=TRIAXIAL, params=params, mode=mode, specimen_path=Path(specimen), output_dir=workdir)
    proc = subprocess.run(["yade", "-n", "-j", "1", "-x", str(SCRIPT), str(jf)],
                          cwd=str(ROOT), capture_output=True, text=True, timeout=TIMEOUT_S)
    out = {"rc": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr, "dir": workdir}
    assert proc.returncode == 0, "yade failed (rc %s):\n%s" % (proc.returncode, proc.stderr[-3000:])
    if mode == "run":
        with np.load(workdir / "result.npz") as z:
            out["arrays"] = {k: z[k].copy() for k in z.files}
        out["result"] = json.loads((workdir / "result.json").read_text())
    if (workdir / "specimen.json").exists():
        out["specimen"] = json.loads((workdir / "specimen.json").read_text())
    return out


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("triaxial_physics")


@pytest.fixture(scope="module")
def jobs(work):
    """The module's YADE runs, queued two at a time (parallel.Jobs) at the first test that
    needs one; the runs from a saved specimen wait for the run that saves it."""
    q = Jobs()
    spec99, spec200 = work / "spec99.yade.gz", work / "spec200.yade.gz"
    assert not spec99.exists()
    f = {}
    # beta_r = 0.2 at 99 kPa, run from scratch (prepares and saves the specimen)
    f["scratch_b02"] = q.submit(run_job, work / "scratch_b02", paper_params(), "run", spec99)
    # mode "prepare" at 200 kPa (sigma3 is a preparation parameter)
    f["prepared_200"] = q.submit(run_job, work / "prep200", paper_params(confining_pressure_kpa=200.0),
                                 "prepare", spec200)
    # the same case again, started from the saved specimen
    f["reuse_b02"] = q.submit(run_job, work / "reuse_b02", paper_params(), "run", spec99,
                              after=f["scratch_b02"])
    # beta_r = 0 on the same specimen: only shear-time parameters differ
    f["reuse_b0"] = q.submit(run_job, work / "reuse_b0", paper_params(beta_r=0.0), "run", spec99,
                             after=f["scratch_b02"])
    f["run_200"] = q.submit(run_job, work / "run200", paper_params(confining_pressure_kpa=200.0), "run",
                            spec200, after=f["prepared_200"])
    yield f
    q.close()


@pytest.fixture(scope="module")
def scratch_b02(jobs):
    return jobs["scratch_b02"].result()


@pytest.fixture(scope="module")
def reuse_b02(jobs):
    return jobs["reuse_b02"].result()


@pytest.fixture(scope="module")
def reuse_b0(jobs):
    return jobs["reuse_b0"].result()


@pytest.fixture(scope="module")
def prepared_200(jobs):
    return jobs["prepared_200"].result()


@pytest.fixture(scope="module")
def run_200(jobs):
    return jobs["run_200"].result()


def peak(r):
    a = r["arrays"]
    i = int(np.argmax(a["deviatoric_stress"]))
    return a["deviatoric_stress"][i], a["axial_strain"][i]


def strain_to_95pct_peak(r):
    """Axial strain where q first reaches 95 % of its peak.

    At 1000 particles the beta_r=0.2 curve has a flat top (q within +-3 %
    from 4 % to 8 % strain), so the argmax location is noise. This measure
    is a stable proxy for "strain at peak"."""
    a = r["arrays"]
    q = a["deviatoric_stress"]
    i = int(np.argmax(q >= 0.95 * q.max()))
    return a["axial_strain"][i]


# ------------------------------------------------------------------ contract

def test_outputs_follow_the_contract(scratch_b02):
    a = scratch_b02["arrays"]
    n = len(a["axial_strain"])
    # "a few hundred records, evenly in axial strain"
    assert 150 <= n <= 1000
    for k in ARRAYS:
        assert k in a, k
        assert a[k].dtype == np.float64 and a[k].ndim == 1 and len(a[k]) == n, k
        assert np.all(np.isfinite(a[k])), k
    ea = a["axial_strain"]
    assert ea[0] < 1e-3 and ea[-1] >= STRAIN_MAX
    assert np.all(np.diff(ea) > 0)
    res = scratch_b02["result"]
    q, e = peak(scratch_b02)
    assert res["attrs"]["peak_deviatoric_stress"] == pytest.approx(q)
    assert res["attrs"]["axial_strain_at_peak"] == pytest.approx(e)
    assert res["volumetric_strain_sign"] == "contraction_positive"
    assert res["yade_version"].startswith("20")
    assert res["attrs"]["specimen_particle_count"] == N_TEST
    lines = [l for l in scratch_b02["stdout"].splitlines() if l.startswith("GRAINLAB_PROGRESS ")]
    assert lines, "no progress lines"
    recs = [json.loads(l.split(" ", 1)[1]) for l in lines]
    fr = [r["fraction"] for r in recs]
    assert fr == sorted(fr) and fr[-1] == 1.0
    assert {r["phase"] for r in recs} == {"prepare", "shear"}


def test_prepare_mode_writes_specimen(prepared_200, work):
    s = prepared_200["specimen"]
    assert (work / "spec200.yade.gz").exists()
    assert s["particle_count"] == N_TEST
    # stress reached at the end of isotropic consolidation, 1 % control + noise
    for sig in s["stress_reached_pa"]:
        assert sig == pytest.approx(200e3, rel=0.02)
    # no leftover temporary files next to the specimen (atomic save)
    assert not [p for p in os.listdir(work) if p.startswith(".tmp-")]
    # porosity: the paper's 0.373 is not reachable at 1000 particles. Even a
    # frictionless compaction leaves a loose layer along the walls, and that
    # layer weighs about 2x more in the box porosity than at 10000 particles.
    # We accept 0.36-0.43 and require the script to say so.
    assert 0.36 <= s["porosity"] <= 0.43
    if abs(s["porosity"] - 0.373) > 0.005:
        assert any("porosity" in w for w in s["warnings"])


def test_saved_specimen_gives_the_same_curve(scratch_b02, reuse_b02):
    # Run-from-scratch shears from the file it has just saved and reloaded, so
    # both paths should match bit for bit on one thread. The 1e-9 tolerance
    # only absorbs printing/rounding.
    for k in ARRAYS:
        np.testing.assert_allclose(reuse_b02["arrays"][k], scratch_b02["arrays"][k],
                                   rtol=1e-9, atol=1e-12, err_msg=k)
    assert reuse_b02["result"]["attrs"]["specimen_prepared_in_this_run"] is False


# ------------------------------------------------------------------ physics

def test_peak_strength_with_rolling_resistance_matches_paper(scratch_b02):
    q, e = peak(scratch_b02)
    ratio = q / 99e3
    # Paper: q/sigma3 = 2 sin(41.8)/(1 - sin(41.8)) = 4.0 at 99 kPa. At 1000-2000
    # particles we measure 4.1-4.3. Porosity is about 0.02 above the paper's
    # and rigid walls stiffen a small sample. The band is +-20 %. The YADE
    # alphaKr=0.2 reading gives about 8, and alphaKr=0 gives 2.5, both well
    # outside.
    assert 3.2 <= ratio <= 4.8, ratio
    # the peak is reached at a few % of axial strain (95 % of it at about 4 %)
    e95 = strain_to_95pct_peak(scratch_b02)
    assert 0.015 <= e95 <= 0.06, e95


def test_rolling_resistance_raises_peak_delays_it_and_softens_less(scratch_b02, reuse_b0):
    q2, e2 = peak(scratch_b02)
    q0, e0 = peak(reuse_b0)
    # Paper: without rolling resistance the peak is about 40 % lower and comes at
    # about 2 % strain. We require at least 25 % lower, a margin for
    # small-sample scatter.
    assert q0 < 0.75 * q2, (q0, q2)
    # earlier peak: 95 % of the peak is reached sooner, and the peak itself is
    # at about 2 % (we allow 3.5 %)
    assert strain_to_95pct_peak(reuse_b0) < strain_to_95pct_peak(scratch_b02)
    assert e0 <= 0.035, e0
    # Paper: "the post-peak softening is more pronounced without rolling resistance". Compared
    # at the same axial strain, the end of the run (STRAIN_MAX): the drop from each peak. A
    # 1,000-grain curve's peak is a noisy maximum, by about +-3 % (strain_to_95pct_peak), so
    # softening must exceed 5 % and the difference 3 % to be more than that noise.
    a0, a2 = reuse_b0["arrays"], scratch_b02["arrays"]
    soft0 = 1 - a0["deviatoric_stress"][-1] / q0
    soft2 = 1 - a2["deviatoric_stress"][-1] / q2
    print("drop from the peak at %.0f %% strain: %.3f without, %.3f with rolling resistance"
          % (100 * STRAIN_MAX, soft0, soft2))
    assert soft0 > 0.05, soft0
    assert soft0 > soft2 + 0.03, (soft0, soft2)


def test_dense_specimen_contracts_then_dilates(scratch_b02):
    a = scratch_b02["arrays"]
    ev, ea = a["volumetric_strain"], a["axial_strain"]  # contraction positive
    i = int(np.argmax(ev))
    # small initial contraction (we measure about 0.3-0.4 %), reached early...
    assert 5e-4 < ev[i] < 0.02, ev[i]
    assert ea[i] < 0.03, ea[i]
    # ...then clear dilation: at 8 % strain the volume is above its initial value
    assert ev[-1] < -0.01, ev[-1]


def test_peak_scales_with_confining_pressure(scratch_b02, run_200):
    q99, _ = peak(scratch_b02)
    q200, _ = peak(run_200)
    # Paper Fig 3: peak roughly proportional to sigma3. At 2000 particles we
    # measure q/sigma3 = 4.27, 3.79, 3.82 at 99, 200, 300 kPa (-11 %). The
    # rolling spring of eqs 6-8 is elastic, has no threshold and its stiffness
    # does not grow with pressure, while contact forces grow with sigma3. So
    # the rolling contribution to the normalised strength shrinks as sigma3
    # rises. That is a property of the paper's law, not noise. We accept
    # -20 %/+15 %; the two packings also scatter by a few %.
    r = (q200 / 200e3) / (q99 / 99e3)
    print("normalised peak ratio 200/99 kPa: %.3f" % r)
    assert 0.80 <= r <= 1.15, r


def test_shear_is_quasi_static(scratch_b02, reuse_b0, run_200):
    for res in (scratch_b02, reuse_b0, run_200):
        a = res["arrays"]
        # the inertial number is imposed at 1e-3 from sigma3, and the measured
        # value (from the true mean stress, higher under shear) stays below it
        assert np.max(a["inertial_number"][1:]) < 2e-3
        # YADE unbalanced force ratio: around 0.02 in a quasi-static test;
        # 0.1 would mean a dynamic collapse
        assert np.median(a["unbalanced_force"]) < 0.05
        assert np.max(a["unbalanced_force"]) < 0.2
        # lateral stress held at sigma3: mean stress p = sigma3 + q/3
        p_expected = res["result"]["specimen"]["prep_params"]["confining_pressure_kpa"] * 1e3 \
            + a["deviatoric_stress"] / 3
        np.testing.assert_allclose(a["mean_stress"], p_expected, rtol=0.03)


# ------------------------------------------------------------------ failures

def _raw_run(workdir, params, mode, specimen, **raw):
    """The script on the job file the service writes, with `raw` parameters put in unchecked."""
    jf = write_job(kind=TRIAXIAL, params=params, mode=mode, specimen_path=specimen, output_dir=workdir)
    job = json.loads(jf.read_text())
    job["params"].update(raw)
    jf.write_text(json.dumps(job))
    return subprocess.run(["yade", "-n", "-j", "1", "-x", str(SCRIPT), str(jf)],
                          cwd=str(ROOT), capture_output=True, text=True, timeout=120)


def test_specimen_with_other_preparation_is_refused(work, scratch_b02):
    # sigma3 is a preparation parameter: reusing the 99 kPa specimen for a
    # 150 kPa case would silently give wrong physics, so the script refuses
    proc = _raw_run(work / "mismatch", paper_params(confining_pressure_kpa=150.0), "run",
                    work / "spec99.yade.gz")
    assert proc.returncode not in (0, 3)
    assert "prepared with other parameters" in proc.stderr


def test_bad_job_exits_nonzero(work):
    proc = _raw_run(work / "bad", paper_params(), "run", work / "nospec.yade.gz", rolling_law="sideways")
    assert proc.returncode == 2
    assert "rolling_law" in proc.stderr

"""Checkpoints and resume of an impact, with real YADE children (impact_checkpoint.py).

Writing checkpoints moves no figure; a run SIGKILLed at about 60 % and run again with the same job
resumes from its last checkpoint and ends with the uninterrupted run's records (to the bit but for
the last bit of the sums over every contact: simulations/IMPACT.md, "Checkpoints"); a run stopped
by the service's stop-requested file checkpoints, exits with EXIT_STOPPED and resumes; a damaged
checkpoint and one of another job are skipped, naming why, and the run starts afresh; a checkpoint
folder that cannot be made leaves the run without checkpoints and its figures unmoved.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from devkit.checkpoints import newest_fraction, run_child, stop_once_checkpointed
from simulations import get_kind
from simulations.runner import EXIT_STOPPED, child_env, write_job
from tests.goldens import make

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")

KIND = get_kind("impact")
# the goldens' layer; an impact long enough to kill in its middle, its contacts made
# again every 20 steps (the pauses where a checkpoint can be written)
SMALL = {**make.IMPACT, "duration_s": 0.06, "impact_renewal_steps": 20}
# sums over every contact: the resumed run's collider makes a few wall contacts in another order
# than the uninterrupted run's (the same contacts), so these may differ in their last bit
CONTACT_SUMS = ("strain_energy", "energy_balance_error")
ROUND_OFF = 1e-14   # of the array's largest |value|: their last bits (IMPACT.md, "Checkpoints")
# the golden case (no renewals: a checkpoint at a pause after a ledger's pass), long enough to kill
NO_RENEWAL = {**make.IMPACT, "duration_s": 0.06}
# without renewals the resumed scene is the one O.load reads, whose contacts sit in another order
# than the running scene's: every body's force sums round differently, the motion by its last
# bits, grown over the rest of the case (IMPACT.md, "Checkpoints")
ROUND_OFF_NO_RENEWAL = 1e-12


def job_file(work: Path, name: str, params: dict, *, mode: str = "run", interval: float | None = 0.05) -> Path:
    return write_job(kind=KIND, params=params, mode=mode, specimen_path=work / "layer.yade.gz",
                     output_dir=work / name, checkpoint_dir=None if interval is None else work / "ck",
                     checkpoint_interval_s=interval or 1.0, checkpoint_max_share=1.0)  # as often as asked


def run(job: Path, kill_at: float | None = None) -> dict | None:
    """The child run to its end (its result.json), or SIGKILLed as soon as it has written a
    checkpoint at kill_at of the case or beyond."""
    code, err = run_child(KIND, job, kill_at, timeout_s=300)
    if kill_at is not None:
        assert code == -signal.SIGKILL, f"the child ended before {kill_at}: {err[-2000:]}"
        return None
    assert code == 0, err[-2000:]
    record = "specimen.json" if json.loads(job.read_text())["mode"] == "prepare" else "result.json"
    return json.loads((job.parent / record).read_text())


def arrays(job: Path) -> dict[str, np.ndarray]:
    with np.load(job.parent / "result.npz") as z:
        return {k: z[k] for k in z.files}


def checkpoints(work: Path) -> list[Path]:
    return sorted((work / "ck").iterdir(), reverse=True)


def assert_as_uninterrupted(now: dict, full: dict) -> None:
    """The uninterrupted run's records: to the bit, the sums over every contact to round-off."""
    assert set(now) == set(full)
    for name, values in full.items():
        if name in CONTACT_SUMS:
            scale = np.max(np.abs(values))
            assert np.max(np.abs(now[name] - values)) <= ROUND_OFF * scale, name
        else:
            assert np.array_equal(now[name], values), name


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    work = tmp_path_factory.mktemp("impck")
    run(job_file(work, "prepare", SMALL, mode="prepare", interval=None))
    return work


@pytest.fixture(scope="module")
def uninterrupted(work):
    job = job_file(work, "full", SMALL, interval=None)   # no checkpoints
    return run(job), arrays(job)


def test_writing_checkpoints_does_not_move_the_figures(work, uninterrupted):
    full, full_arrays = uninterrupted
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "every-pause", SMALL, interval=1e-6)   # a checkpoint at renewal pauses
    result = run(job)
    # several mid-run; not a fixed count, as each save stretches the interval to its wall time
    assert result["checkpoints"]["written"] >= 3 and result["resumed_from"] is None
    assert full["checkpoints"]["written"] == 0
    now = arrays(job)
    for name, values in full_arrays.items():
        assert np.array_equal(now[name], values), name
    for name, value in full["attrs"].items():   # every scalar but the machine's speed
        if "wall" not in name and name != "particle_steps_per_s":
            assert result["attrs"][name] == value or value != value == result["attrs"][name], name
    assert not (work / "ck").exists()   # removed once the result is written


def test_the_golden_impact_with_checkpoints_keeps_its_figures(work):
    # the golden case (no renewals: its scene paused for each checkpoint) on the same layer
    stored = make.read(make.GOLDENS[4])
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "golden", make.IMPACT, interval=1e-6)
    result = run(job)
    if result["yade_version"] != stored["yade_version"]:
        pytest.skip(f"the records were made with YADE {stored['yade_version']}")
    # the release's, then one at least at a pause after a ledger pass; how many more follows the
    # machine's speed, since each save stretches the interval to its own wall time
    assert result["checkpoints"]["written"] >= 2
    now = arrays(job)
    assert set(now) == set(stored["arrays"])
    for name, values in stored["arrays"].items():
        assert np.array_equal(now[name], values), name


def test_a_run_killed_at_60_percent_resumes_and_ends_as_the_uninterrupted_one(work, uninterrupted):
    full, full_arrays = uninterrupted
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "killed", SMALL)
    run(job, kill_at=0.6)
    assert checkpoints(work)
    assert not (job.parent / "result.json").exists()
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "impact" and at["fraction"] >= 0.5, at
    assert at["iteration"] > 0 and at["time"] > 0
    assert_as_uninterrupted(arrays(job), full_arrays)
    for name in ("max_projectile_force", "max_bottom_force_increase", "final_penetration", "impact_iterations",
                 "contacts_opened", "contacts_made", "final_contact_opening_bending_loss", "first_contact_time",
                 "impulse_projectile_force", "initial_total_energy", "static_bottom_force", "end_time"):
        assert result["attrs"][name] == full["attrs"][name], name
    assert result["attrs"]["max_abs_energy_balance_error"] == pytest.approx(
        full["attrs"]["max_abs_energy_balance_error"], rel=ROUND_OFF)
    assert not (work / "ck").exists()   # removed once the result is written


def test_a_run_killed_after_its_release_resumes_there_from_the_layer(work, uninterrupted):
    full, full_arrays = uninterrupted
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "early", SMALL, interval=3600.0)   # the release's checkpoint only
    run(job, kill_at=0.0)
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "release" and at["fraction"] == 0.0 and at["scene"] == "layer", at
    now = arrays(job)   # the layer loaded and released as the uninterrupted run did: to the bit
    for name, values in full_arrays.items():
        assert np.array_equal(now[name], values), name


def test_a_run_killed_after_its_release_resumes_from_its_scene_when_the_layer_is_gone(work, uninterrupted):
    full, full_arrays = uninterrupted
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "no-layer", SMALL, interval=3600.0)
    run(job, kill_at=0.0)
    # the same job with its layer gone (the path is not part of a checkpoint's identity)
    job = write_job(kind=KIND, params=SMALL, mode="run", specimen_path=work / "gone.yade.gz", output_dir=job.parent,
                    checkpoint_dir=work / "ck", checkpoint_interval_s=3600.0)
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "release" and "scene" not in at, at
    assert not (work / "gone.yade.gz").exists()   # resumed, not deposited again
    now = arrays(job)   # the scene read back as saved, no renewal: to the bit
    for name, values in full_arrays.items():
        assert np.array_equal(now[name], values), name


def test_a_stop_request_makes_the_child_checkpoint_and_exit_then_a_rerun_resumes(work, uninterrupted):
    full, full_arrays = uninterrupted
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "stopped", SMALL, interval=3600.0)   # no checkpoint falls due by itself
    code, out, err = stop_once_checkpointed(KIND, job)   # once released
    assert code == EXIT_STOPPED, err[-2000:]
    assert "stopping as the service asked" in out
    assert not (job.parent / "result.json").exists()
    assert newest_fraction(work / "ck") > 0.0   # a checkpoint past the release
    (job.parent / "stop-requested").unlink()
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "impact" and at["fraction"] > 0.0, at
    assert_as_uninterrupted(arrays(job), full_arrays)


@pytest.fixture(scope="module")
def uninterrupted_no_renewal(work):
    job = job_file(work, "full-no-renewal", NO_RENEWAL, interval=None)
    return run(job), arrays(job)


def test_without_renewals_a_run_killed_past_its_middle_resumes_from_there(work, uninterrupted_no_renewal):
    full, full_arrays = uninterrupted_no_renewal
    shutil.rmtree(work / "ck", ignore_errors=True)
    # a checkpoint at every ledger pass it can (each save stretches the interval to its own wall time),
    # so that one lands past the middle however slow the machine
    job = job_file(work, "killed-no-renewal", NO_RENEWAL, interval=1e-6)
    run(job, kill_at=0.5)
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "impact" and at["fraction"] >= 0.5, at
    now = arrays(job)
    assert set(now) == set(full_arrays)
    for name, values in full_arrays.items():
        scale = np.max(np.abs(values)) or 1.0
        assert np.max(np.abs(now[name] - values)) <= ROUND_OFF_NO_RENEWAL * scale, name
    assert result["attrs"]["impact_iterations"] == full["attrs"]["impact_iterations"]
    for name in ("max_projectile_force", "max_bottom_force_increase", "final_penetration"):
        assert result["attrs"][name] == pytest.approx(full["attrs"][name], rel=ROUND_OFF_NO_RENEWAL), name


def test_without_renewals_a_stop_request_is_answered_at_the_next_ledger_pass(work, uninterrupted_no_renewal):
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "stopped-no-renewal", NO_RENEWAL, interval=3600.0)   # none falls due by itself
    code, out, err = stop_once_checkpointed(KIND, job)   # once released
    assert code == EXIT_STOPPED, err[-2000:]
    assert newest_fraction(work / "ck") > 0.0   # a checkpoint past the release
    (job.parent / "stop-requested").unlink()
    result = run(job)
    assert result["resumed_from"]["at"] == "impact"
    assert result["attrs"]["impact_iterations"] == uninterrupted_no_renewal[0]["attrs"]["impact_iterations"]


def _killed_with_checkpoints(work: Path, name: str) -> Path:
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, name, SMALL)
    run(job, kill_at=0.6)
    assert len(checkpoints(work)) >= 2   # 3 when the kill came before the oldest was removed
    return job


def test_a_damaged_checkpoint_is_skipped_and_the_run_starts_afresh(work, uninterrupted):
    full, full_arrays = uninterrupted
    job = _killed_with_checkpoints(work, "damaged")
    newest, *older = checkpoints(work)
    scene = newest / "scene.yade.gz"
    data = bytearray(scene.read_bytes())
    data[len(data) // 2] ^= 0xFF                                        # one byte flipped
    scene.write_bytes(bytes(data))
    for folder in older:   # the kill may have come while a folder was made or removed
        state = folder / "state.npz"
        if state.exists():
            state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])  # cut short
    result = run(job)
    assert result["resumed_from"] is None
    skipped = [w for w in result["warnings"] if "skipped" in w]
    assert any(str(newest) in w and "scene.yade.gz does not match its checksum" in w for w in skipped), skipped
    for folder in older:
        assert any(str(folder) in w and ("state.npz does not match its checksum" in w or "no readable manifest" in w)
                   for w in skipped), skipped
    now = arrays(job)
    for name, values in full_arrays.items():   # a fresh start from the same layer: the uninterrupted run
        assert np.array_equal(now[name], values), name


def test_a_checkpoint_of_another_job_is_skipped(work, uninterrupted):
    _killed_with_checkpoints(work, "other-of")
    job = job_file(work, "other", {**SMALL, "beta_r": 0.1})
    result = run(job)
    assert result["resumed_from"] is None
    assert any("belongs to another job (params.beta_r differ)" in w for w in result["warnings"]), result["warnings"]
    assert result["attrs"]["max_projectile_force"] != uninterrupted[0]["attrs"]["max_projectile_force"]


def test_the_resume_benchmark_compares_runs(work, tmp_path):
    # bench/yade/impact_resume.py at tiny scale on the module's layer, so that IMPACT.md's command keeps working
    shutil.copy(work / "layer.yade.gz", tmp_path / "layer.yade.gz")
    proc = subprocess.run([sys.executable, "-m", "bench.yade.impact_resume", str(tmp_path), "--duration", "0.02",
                           "--kill", "0.3"], cwd=Path(__file__).resolve().parents[2], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [json.loads(ln) for ln in proc.stdout.splitlines() if ln.startswith("{")]
    compared = {ln["compare"]: ln for ln in lines if "compare" in ln}
    assert set(compared) == {"uninterrupted twice", "writing a checkpoint at every pause", "resumed"}
    assert all(row["bit_equal"] for row in compared["uninterrupted twice"]["arrays"].values())
    assert compared["resumed"]["resumed_from"]["at"] == "impact" and compared["resumed"]["scene_bytes"]


def test_a_checkpoint_dir_that_cannot_be_made_leaves_the_run_without_checkpoints(work, uninterrupted):
    (work / "a-file").write_text("")
    job = write_job(kind=KIND, params=SMALL, mode="run", specimen_path=work / "layer.yade.gz",
                    output_dir=work / "unwritable", checkpoint_dir=work / "a-file" / "ck", checkpoint_interval_s=0.05)
    result = run(job)
    assert any("cannot be made" in w and "keeps no checkpoints" in w for w in result["warnings"]), result["warnings"]
    assert result["checkpoints"]["written"] == 0 and result["resumed_from"] is None
    now = arrays(job)
    for name, values in uninterrupted[1].items():
        assert np.array_equal(now[name], values), name


def test_the_scene_save_benchmark_times_both_formats(work, tmp_path):
    # bench/yade/scene_save_cost.py on the module's layer, so that bench/README.md's command keeps working
    script = Path(__file__).resolve().parents[2] / "bench" / "yade" / "scene_save_cost.py"
    argv = ["yade", "-n", "-j", "1", "-x", str(script), str(work / "layer.yade.gz"), str(tmp_path / "ss")]
    proc = subprocess.run(argv, env=child_env(), capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    rows = [json.loads(ln.split(" ", 1)[1]) for ln in proc.stdout.splitlines() if ln.startswith("SCENE_SAVE ")]
    assert proc.returncode == 0 and len(rows) == 4, proc.stderr[-2000:]
    assert {r["format"] for r in rows} == {"yade.gz", "yade"} and all(r["save_s"] > 0 and r["bytes"] > 0 for r in rows)
    assert not (tmp_path / "ss").exists()

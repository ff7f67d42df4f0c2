"""Checkpoints and resume of a triaxial shear, with real YADE children (yade_checkpoint.py).

A run that writes checkpoints gives the golden figures to the bit; a run SIGKILLed at about
60 % and run again with the same job resumes from its last checkpoint and ends with the
records an uninterrupted run makes (simulations/TRIAXIAL.md, "Checkpoints", says how close);
a damaged checkpoint and one of another job are skipped, naming why, and the run starts afresh.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from devkit.checkpoints import newest_fraction, run_child, stop_once_checkpointed
from simulations import get_kind
from simulations.runner import EXIT_STOPPED, child_env, write_job
from tests.goldens import make

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")

KIND = get_kind("triaxial")
# the goldens' case; renewals (the pauses where a checkpoint can be written) every 200 steps
SMALL = {**make.TRIAXIAL, "shear_renewal_steps": 200}


def job_file(work: Path, name: str, params: dict, *, mode: str = "run", interval: float = 0.05) -> Path:
    return write_job(kind=KIND, params=params, mode=mode, specimen_path=work / "specimen.yade.gz",
                     output_dir=work / name, checkpoint_dir=work / "ck", checkpoint_interval_s=interval,
                     checkpoint_max_share=1.0)  # as often as asked, whatever a save costs


def run(job: Path, kill_at: float | None = None) -> dict | None:
    """The child run to its end (its result.json), or SIGKILLed as soon as it has written a
    checkpoint at kill_at of the case or beyond."""
    code, err = run_child(KIND, job, kill_at, timeout_s=600)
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


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    work = tmp_path_factory.mktemp("ckpt")
    run(job_file(work, "prepare", SMALL, mode="prepare"))
    return work


@pytest.fixture(scope="module")
def uninterrupted(work):
    job = job_file(work, "full", SMALL)
    return run(job), arrays(job)


def test_writing_checkpoints_does_not_move_the_golden_figures(tmp_path):
    # the golden case with a checkpoint at the start of the shear and at its renewal
    stored = make.read(make.GOLDENS[1])
    run(job_file(tmp_path, "prepare", make.TRIAXIAL, mode="prepare"))
    job = job_file(tmp_path, "run", make.TRIAXIAL, interval=0.01)
    result = run(job)
    if result["yade_version"] != stored["yade_version"]:
        pytest.skip(f"the records were made with YADE {stored['yade_version']}")
    assert result["checkpoints"]["written"] >= 2 and result["resumed_from"] is None
    now = arrays(job)
    assert set(now) == set(stored["arrays"])
    for name, values in stored["arrays"].items():
        assert np.array_equal(now[name], values), name
    assert not (tmp_path / "ck").exists()   # removed once the result is written


def test_checkpoints_take_at_most_their_share_of_the_run(work, uninterrupted):
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = write_job(kind=KIND, params=SMALL, mode="run", specimen_path=work / "specimen.yade.gz",
                    output_dir=work / "share", checkpoint_dir=work / "ck", checkpoint_interval_s=0.01,
                    checkpoint_max_share=1e-4)   # the next one due 10,000 saves' time later
    result = run(job)
    assert result["checkpoints"]["written"] == 1   # the start of the shear's only
    assert uninterrupted[0]["checkpoints"]["written"] > 3   # the same run, every pause


def test_a_run_told_to_keep_its_checkpoints_leaves_them_to_its_caller(work):
    # as a worker's runs are: a cut-off attempt's child must not remove what its replacement resumes from
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = write_job(kind=KIND, params=SMALL, mode="run", specimen_path=work / "specimen.yade.gz",
                    output_dir=work / "keep", checkpoint_dir=work / "ck", checkpoint_interval_s=3600.0,
                    checkpoint_max_share=1.0, checkpoint_keep=True)
    result = run(job)
    assert result["checkpoints"]["written"] == 1 and len(checkpoints(work)) == 1   # the start of the shear's
    shutil.rmtree(work / "ck")


def test_a_run_killed_at_60_percent_resumes_and_ends_as_the_uninterrupted_one(work, uninterrupted):
    full, full_arrays = uninterrupted
    job = job_file(work, "killed", SMALL)
    run(job, kill_at=0.6)
    assert checkpoints(work)
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "shear" and 0.6 <= at["fraction"] < 0.8, at
    resumed = arrays(job)
    assert set(resumed) == set(full_arrays)
    # the records taken before the checkpoint are the saved ones, to the bit
    n = int(np.searchsorted(full_arrays["time"], at["time"], side="left"))
    assert n > 0.5 * len(full_arrays["time"])
    for name in full_arrays:
        assert np.array_equal(resumed[name][:n], full_arrays[name][:n]), name
    # after it, not to the bit: TriaxialStressController does not save the smoothed translation of
    # its stress-controlled walls nor their stiffnesses (simulations/TRIAXIAL.md, "Checkpoints"); the
    # first record after the resume is within round-off, the rest within the chaos that follows
    assert abs(resumed["axial_strain"][n] / full_arrays["axial_strain"][n] - 1) < 1e-6
    assert abs(len(resumed["time"]) - len(full_arrays["time"])) <= 1
    m = min(len(resumed["time"]), len(full_arrays["time"]))
    for name in ("axial_strain", "deviatoric_stress", "volumetric_strain", "mean_stress", "porosity"):
        scale = np.max(np.abs(full_arrays[name]))
        assert np.max(np.abs(resumed[name][:m] - full_arrays[name][:m])) < 0.05 * scale, name
    for name in ("peak_deviatoric_stress", "final_volumetric_strain", "final_porosity"):
        assert result["attrs"][name] == pytest.approx(full["attrs"][name], rel=0.05), name
    assert result["attrs"]["shear_iterations"] == pytest.approx(full["attrs"]["shear_iterations"], rel=0.05)
    assert not (work / "ck").exists()   # removed once the result is written


def test_a_run_killed_after_the_start_of_its_shear_resumes_there(work, uninterrupted):
    full, full_arrays = uninterrupted
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "early", SMALL, interval=3600.0)   # the start of the shear's checkpoint only
    run(job, kill_at=0.0)
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "shear_start" and at["fraction"] == 0.0, at
    # from the specimen, sheared as the uninterrupted run was: to the bit
    assert at["scene"] == "specimen"
    resumed = arrays(job)
    for name in full_arrays:
        assert np.array_equal(resumed[name], full_arrays[name]), name
    assert result["attrs"]["shear_iterations"] == full["attrs"]["shear_iterations"]


def test_a_stop_request_makes_the_child_checkpoint_and_exit_then_a_rerun_resumes(work, uninterrupted):
    full, full_arrays = uninterrupted
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = job_file(work, "stopped", SMALL, interval=3600.0)   # no checkpoint falls due by itself
    code, out, err = stop_once_checkpointed(KIND, job, after_s=0.3)   # once the shear has started
    assert code == EXIT_STOPPED, err[-2000:]
    assert "stopping as the service asked" in out
    assert not (job.parent / "result.json").exists()
    assert newest_fraction(work / "ck") > 0.0   # a checkpoint past the start of the shear
    (job.parent / "stop-requested").unlink()
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "shear" and at["fraction"] > 0.0, at
    assert abs(len(arrays(job)["time"]) - len(full_arrays["time"])) <= 1


# the same case without renewals: the shear's tick pauses the scene when a checkpoint is due
NO_RENEWAL = {**SMALL, "shear_renewal_steps": 0}


def test_without_renewals_pausing_for_checkpoints_moves_no_figure_and_a_killed_run_resumes(work):
    shutil.rmtree(work / "ck", ignore_errors=True)
    job = write_job(kind=KIND, params=NO_RENEWAL, mode="run", specimen_path=work / "specimen.yade.gz",
                    output_dir=work / "full-no-renewal", checkpoint_dir=None)
    full, full_arrays = run(job), arrays(job)
    job = job_file(work, "every-pause-no-renewal", NO_RENEWAL, interval=0.01)
    result = run(job)
    assert result["checkpoints"]["written"] >= 3
    for name, values in full_arrays.items():
        assert np.array_equal(arrays(job)[name], values), name
    job = job_file(work, "killed-no-renewal", NO_RENEWAL)
    run(job, kill_at=0.6)
    result = run(job)
    at = result["resumed_from"]
    assert at is not None and at["at"] == "shear" and at["fraction"] >= 0.5, at
    resumed = arrays(job)
    n = int(np.searchsorted(full_arrays["time"], at["time"], side="left"))
    for name in full_arrays:   # the records before the checkpoint are the saved ones
        assert np.array_equal(resumed[name][:n], full_arrays[name][:n]), name
    # after it within the chaos that follows, as with renewals (the walls' unsaved state)
    m = min(len(resumed["time"]), len(full_arrays["time"]))
    # (εv, a small difference of large strains, is not bounded: TRIAXIAL.md, "Checkpoints")
    for name in ("axial_strain", "deviatoric_stress"):
        scale = np.max(np.abs(full_arrays[name]))
        assert np.max(np.abs(resumed[name][:m] - full_arrays[name][:m])) < 0.05 * scale, name
    assert result["attrs"]["peak_deviatoric_stress"] == pytest.approx(full["attrs"]["peak_deviatoric_stress"], rel=0.05)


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
    for name in full_arrays:   # a fresh start from the same specimen: the uninterrupted run
        assert np.array_equal(now[name], full_arrays[name]), name


def test_a_checkpoint_of_another_job_is_skipped(work, uninterrupted):
    _killed_with_checkpoints(work, "other-of")
    job = job_file(work, "other", {**SMALL, "beta_r": 0.1})
    result = run(job)
    assert result["resumed_from"] is None
    assert any("belongs to another job (params.beta_r differ)" in w for w in result["warnings"]), result["warnings"]
    assert result["attrs"]["peak_deviatoric_stress"] != uninterrupted[0]["attrs"]["peak_deviatoric_stress"]


def test_the_cost_benchmark_times_checkpoints(tmp_path):
    # bench/yade/checkpoint_cost.py at tiny scale, so that bench/README.md's command keeps working
    script = Path(__file__).resolve().parents[2] / "bench" / "yade" / "checkpoint_cost.py"
    proc = subprocess.run(["yade", "-n", "-j", "1", "-x", str(script), "100", "5", "2", str(tmp_path / "ck")],
                          env=child_env(), capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("CHECKPOINT_COST ")]
    assert proc.returncode == 0 and line, proc.stderr[-2000:]
    cost = json.loads(line[0].split(" ", 1)[1])
    assert len(cost["save_s"]) == 2 and all(s > 0 for s in cost["save_s"])
    assert cost["contacts"] > cost["particles"] > 0 and cost["scene_bytes"] > 0
    assert not (tmp_path / "ck").exists()


def test_a_checkpoint_dir_that_cannot_be_made_leaves_the_run_without_checkpoints(work, uninterrupted):
    (work / "a-file").write_text("")
    job = write_job(kind=KIND, params=SMALL, mode="run", specimen_path=work / "specimen.yade.gz",
                    output_dir=work / "unwritable", checkpoint_dir=work / "a-file" / "ck", checkpoint_interval_s=0.05)
    result = run(job)
    assert any("cannot be made" in w and "keeps no checkpoints" in w for w in result["warnings"]), result["warnings"]
    assert result["checkpoints"]["written"] == 0
    now = arrays(job)
    for name, values in uninterrupted[1].items():
        assert np.array_equal(now[name], values), name

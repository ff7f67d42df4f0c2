"""Resumable cases (issue 29), against real workers and YADE: a case whose worker is SIGKILLed at
about 60 % resumes in its next attempt from its checkpoint and ends as an uninterrupted run of it
does (simulations/TRIAXIAL.md, "Checkpoints", says how close); a damaged checkpoint is skipped; a case
stopped at the time limit goes on from its checkpoint in a new attempt, and its checkpoints go once it
is done."""

from __future__ import annotations

import os
import re
import signal
import threading
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from tests.goldens import make
from tests.stack import Stack, wait_for
from tests.workers.test_execution import running_case, submit, yade_children

# a case whose shear runs about a minute on one core (long beside a YADE child's start, which a
# resumed case pays twice), with a checkpoint every second of wall time (at the pause before each
# contact renewal, every 200 steps); to a moderate strain, where the box still holds the grains (at
# 0.5 a 300-grain specimen's grains can leave by its corners)
CASE = {"n_particles": 1000, "axial_strain_max": 0.15, "shear_renewal_steps": 200}
FAST_CHECKPOINTS = {"GRAINLAB_CHECKPOINT_INTERVAL_S": "1", "GRAINLAB_CHECKPOINT_MAX_SHARE": "1"}
# the goldens' layer made 3 x 3 m and a 1 s impact (the projectile rebounds and lands again, and is
# not at rest before its end: some 30 s on one core), its contacts made again every 20 steps: the
# pauses where an impact checkpoints (without renewals it checkpoints at its release only)
IMPACT = {**make.IMPACT, "layer_size_m": [3.0, 3.0, 0.9], "duration_s": 1.0, "impact_renewal_steps": 20}


def case_of(stack: Stack, case_id: int) -> dict:
    with stack.client() as c:
        return c.get(f"/api/cases/{case_id}").json()


def checkpointed_at(stack: Stack, case_id: int, fraction: float) -> dict | None:
    """The running attempt once its newest checkpoint is at ``fraction`` of the case or beyond."""
    attempts = case_of(stack, case_id)["attempts"]
    last = attempts[-1] if attempts else {}
    assert last.get("outcome") in (None, "running"), f"the case ended before a checkpoint at {fraction}: {last}"
    mark = last.get("checkpoint") or {}
    return last if last.get("outcome") == "running" and mark.get("fraction", -1) >= fraction else None


class ChildCPU:
    """The CPU seconds of each attempt's YADE child, read from /proc while it runs (its last reading):
    what an attempt computed, whatever else loads the machine meanwhile."""

    def __init__(self, stack: Stack):
        self.pattern = re.compile(re.escape(str(stack.data_dir / "work")) + r"/case-(\d{8})-(\d{3})/")
        self.seen: dict[tuple[int, int], float] = {}
        self.tick = os.sysconf("SC_CLK_TCK")
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._watch, daemon=True)
        self.thread.start()

    def _watch(self) -> None:
        while not self.done.wait(0.05):
            for proc in Path("/proc").iterdir():
                try:
                    found = self.pattern.search((proc / "cmdline").read_bytes().decode(errors="replace"))
                    if found and b"yade" in (proc / "cmdline").read_bytes():
                        fields = (proc / "stat").read_text().rsplit(")", 1)[1].split()
                        cpu = (int(fields[11]) + int(fields[12])) / self.tick   # utime + stime
                        self.seen[(int(found[1]), int(found[2]))] = cpu
                except (OSError, IndexError, ValueError):
                    continue

    def of(self, case_id: int, attempt: dict) -> float:
        return self.seen[(case_id, attempt["number"])]

    def stop(self) -> None:
        self.done.set()
        self.thread.join(timeout=5)


def records(stack: Stack, tmp_path: Path, case_id: int) -> xr.Dataset:
    """A finished case's netCDF file, as a user downloads it."""
    with stack.client() as c:
        r = c.get(f"/api/cases/{case_id}/result.nc")
    assert r.status_code == 200, r.text
    path = tmp_path / f"case-{case_id}.nc"
    path.write_bytes(r.content)
    with xr.open_dataset(path) as ds:
        return ds.load()


def checkpoint_folder(stack: Stack, case_id: int) -> Path:
    return stack.data_dir / "checkpoints" / f"case-{case_id:08d}"


@pytest.fixture
def stack(tmp_path, redis_url):
    s = Stack(data_dir=tmp_path / "stack", extra_env=FAST_CHECKPOINTS).start()
    yield s
    s.stop_all()


def resumed_cost(spent: list[float], at: dict) -> float:
    """What the interrupted case computed, as a share of an uninterrupted run: the killed attempt's work up
    to the checkpoint the case resumed from, then the resumed attempt (a YADE start, the checkpoint's load,
    what was left). The killed attempt's work after that checkpoint is lost as well; how much depends on how
    late after it the test's kill came, which on a loaded machine is the test's own polling delay, so it is
    printed, not bounded."""
    killed, resumed, whole = spent
    ratio = (min(killed, at["fraction"] * whole) + resumed) / whole
    assert ratio < 1.25, (f"resumed at {at['fraction']:.2f}, the case computed {ratio:.2f}x an uninterrupted run: "
                          f"{spent} s of CPU (killed, resumed, uninterrupted)")
    return ratio


def test_a_case_whose_worker_is_killed_at_60_percent_resumes_and_ends_as_an_uninterrupted_run(stack, tmp_path):
    cpu = ChildCPU(stack)
    study = submit(stack, CASE, name="resume")
    case_id = study["cases"][0]["id"]
    wait_for(lambda: checkpointed_at(stack, case_id, 0.6), 240, "a checkpoint at 60 % of the case", step=0.1)
    stack.stop("worker", sig=signal.SIGKILL)
    wait_for(lambda: not yade_children(stack), 10, "the orphaned YADE child gone")
    assert any(checkpoint_folder(stack, case_id).iterdir())
    stack.start_worker("worker2")
    final = stack.wait_study(study["id"], timeout=300)
    assert final["state"] == "done", str(case_of(stack, case_id)["attempts"])
    killed, resumed = case_of(stack, case_id)["attempts"]
    assert (killed["outcome"], resumed["outcome"]) == ("lost", "done")
    at = resumed["resumed_from"]
    assert at is not None and at["at"] == "shear" and at["fraction"] >= 0.5, at
    assert not checkpoint_folder(stack, case_id).exists()   # removed once the case is done

    # the same case uninterrupted: the study again with rerun, a new case from the start
    again = submit(stack, CASE, name="resume-uninterrupted", rerun=True)
    assert stack.wait_study(again["id"], timeout=300)["state"] == "done"
    (whole,) = case_of(stack, again["cases"][0]["id"])["attempts"]
    assert whole["resumed_from"] is None
    cpu.stop()
    spent = [cpu.of(case_id, killed), cpu.of(case_id, resumed), cpu.of(again["cases"][0]["id"], whole)]
    ratio = resumed_cost(spent, at)
    resumed_ds, whole_ds = (records(stack, tmp_path, i) for i in (case_id, again["cases"][0]["id"]))
    # the records before the checkpoint are the first attempt's, kept in it: to the bit
    n = int((whole_ds["time"].values < at["time"]).sum())
    assert n > 0.5 * whole_ds["time"].size
    for name in [*whole_ds.data_vars, *whole_ds.coords]:
        assert np.array_equal(resumed_ds[name].values[:n], whole_ds[name].values[:n]), name
    # after it, not to the bit: the stress controller's wall memory is not saved, and the difference
    # grows as in any chaotic run. TRIAXIAL.md, "Checkpoints": on a case like this one resumed runs
    # ended within 4.7 % (volumetric strain) and 0.54 % (porosity) of the uninterrupted run, as far
    # as valid runs that differ only in where their contacts are renewed are from each other
    a, b = case_of(stack, case_id)["summary"], case_of(stack, again["cases"][0]["id"])["summary"]
    for name, rel in (("final_volumetric_strain", 0.1), ("final_porosity", 0.01)):
        assert a[name] == pytest.approx(b[name], rel=rel), name
    print(f"killed at {killed['checkpoint']['fraction']:.2f}, resumed at {at['fraction']:.2f}: up to it and after "
          f"{ratio:.2f}x, both attempts {(spent[0] + spent[1]) / spent[2]:.2f}x an uninterrupted run "
          f"({spent} s of CPU)")


def test_an_impact_whose_worker_is_killed_after_the_release_resumes_and_ends_as_an_uninterrupted_run(stack, tmp_path):
    cpu = ChildCPU(stack)
    study = submit(stack, IMPACT, name="impact-resume", kind="impact")
    case_id = study["cases"][0]["id"]
    wait_for(lambda: checkpointed_at(stack, case_id, 0.6), 300, "a checkpoint at 60 % of the impact", step=0.1)
    stack.stop("worker", sig=signal.SIGKILL)
    wait_for(lambda: not yade_children(stack), 10, "the orphaned YADE child gone")
    stack.start_worker("worker2")
    assert stack.wait_study(study["id"], timeout=300)["state"] == "done"
    killed, resumed = case_of(stack, case_id)["attempts"]
    at = resumed["resumed_from"]
    assert at is not None and at["at"] == "impact" and at["fraction"] >= 0.5, at
    again = submit(stack, IMPACT, name="impact-uninterrupted", kind="impact", rerun=True)
    assert stack.wait_study(again["id"], timeout=300)["state"] == "done"
    (whole,) = case_of(stack, again["cases"][0]["id"])["attempts"]
    cpu.stop()
    spent = [cpu.of(case_id, killed), cpu.of(case_id, resumed), cpu.of(again["cases"][0]["id"], whole)]
    ratio = resumed_cost(spent, at)
    resumed_ds, whole_ds = (records(stack, tmp_path, i) for i in (case_id, again["cases"][0]["id"]))
    # to the bit, but for the last bit of the sums over every contact: the resumed run's collider
    # holds a few wall contacts in another order (IMPACT.md, "Checkpoints")
    for name in [*whole_ds.data_vars, *whole_ds.coords]:
        a, b = resumed_ds[name].values, whole_ds[name].values
        if name in ("strain_energy", "energy_balance_error"):
            assert np.max(np.abs(a - b)) <= 1e-14 * np.max(np.abs(b)), name
        else:
            assert np.array_equal(a, b), name
    print(f"impact killed at {killed['checkpoint']['fraction']:.2f}, resumed at {at['fraction']:.2f}: "
          f"up to it and after {ratio:.2f}x, both attempts {(spent[0] + spent[1]) / spent[2]:.2f}x "
          f"an uninterrupted run ({spent} s of CPU)")


def test_a_damaged_checkpoint_is_skipped_and_the_case_runs_afresh(stack):
    study = submit(stack, CASE, name="damaged")
    case_id = study["cases"][0]["id"]
    wait_for(lambda: checkpointed_at(stack, case_id, 0.3), 240, "a checkpoint at 30 % of the case", step=0.1)
    stack.stop("worker", sig=signal.SIGTERM)   # a stop: the child writes its checkpoint and exits
    interrupted = case_of(stack, case_id)["attempts"][-1]
    assert interrupted["outcome"] == "interrupted" and "at a checkpoint" in interrupted["reason"], interrupted
    damaged = []
    for scene in checkpoint_folder(stack, case_id).glob("*/scene.yade.gz"):
        data = bytearray(scene.read_bytes())
        data[len(data) // 2] ^= 0xFF   # one byte flipped in every checkpoint kept
        scene.write_bytes(bytes(data))
        damaged.append(scene.parent.name)
    assert damaged
    stack.start_worker("worker2")
    assert stack.wait_study(study["id"], timeout=300)["state"] == "done"
    case = case_of(stack, case_id)
    assert case["attempts"][-1]["resumed_from"] is None   # from the start, nothing damaged loaded
    skipped = [w for w in case["summary"]["warnings"] if "skipped" in w]
    assert len(skipped) == len(damaged) and all("does not match its checksum" in w for w in skipped), skipped


def test_a_case_stopped_at_the_time_limit_goes_on_from_its_checkpoint(stack):
    # its specimen prepared first, by a worker without the limit: a preparation has no checkpoints
    study = submit(stack, {**CASE, "n_particles": 600, "axial_strain_max": 0.3}, name="time-limit")
    case_id = study["cases"][0]["id"]
    wait_for(lambda: running_case(stack, study["id"]), 240, "the case running")
    stack.stop("worker", sig=signal.SIGTERM)
    stack.start_worker("limited", GRAINLAB_CASE_TIME_LIMIT_S="10")
    final = stack.wait_study(study["id"], timeout=400)
    case = case_of(stack, case_id)
    assert final["state"] == "done", case
    outcomes = [a["outcome"] for a in case["attempts"]]
    assert outcomes[0] == "interrupted" and outcomes[-1] == "done", outcomes
    assert set(outcomes[1:-1]) == {"timed_out"} and len(outcomes) >= 3, outcomes
    for before, after in zip(case["attempts"], case["attempts"][1:]):
        assert after["resumed_from"]["iteration"] == before["checkpoint"]["iteration"], (before, after)
    assert all("at a checkpoint" in a["reason"] for a in case["attempts"][1:-1]), case["attempts"]
    assert not checkpoint_folder(stack, case_id).exists()

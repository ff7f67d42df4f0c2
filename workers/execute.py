"""What the tasks do: prepare a specimen, run a case.

Each function takes an id, re-reads state from the database and returns early
when there is nothing (left) to do, so a redelivered message is harmless.
"""

from __future__ import annotations

import functools
import logging
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path
from collections.abc import Callable
from typing import Any, TypeVar

from pydantic import ValidationError

from core import redact
from core.config import get_settings
from core.fleet import worker_name
from simulations import get_kind
from simulations.runner import (child_env, command, launcher_interpreter, launcher_yade_version, read_result,
                                read_specimen_info, request_stop, write_job)
from storage import cases as case_store
from storage import files, results
from storage import specimens as specimen_store
from storage import trials as trial_store
from storage.db import UNREACHABLE, retried, session_scope, why_unreachable
from storage.provenance import UNKNOWN
from storage.studies import NotFound

from . import calibration as calibrate
from . import dispatch, stopping
from .child import ChildOutcome, run_child

log = logging.getLogger("grainlab.worker")
T = TypeVar("T")


def _stored(what: str, action: Callable[[Any], T]) -> T:
    """``action(session)`` in one transaction, tried again while the database cannot be reached, for up to
    db_patience_s (docs/cluster.md, "The database host cut off")."""
    def once() -> T:
        with session_scope() as session:
            return action(session)
    return retried(once, what=what, patience_s=get_settings().db_patience_s, log=log)


def _beat(what: str, action: Callable[[Any], T], unreachable: T) -> T:
    """A heartbeat's ``action(session)``; ``unreachable`` when the database cannot be reached, so that the
    YADE child runs on through an outage and the next beat tries again."""
    try:
        with session_scope() as session:
            return action(session)
    except UNREACHABLE as error:
        log.warning("%s: the database is unreachable, the child runs on (%s)", what, why_unreachable(error))
        return unreachable


def worker_yade_version() -> str | None:
    """The YADE version this worker runs its children with (GRAINLAB_YADE_VERSION, else asked of the
    launcher once per process); None when the launcher does not say."""
    settings = get_settings()
    return launcher_yade_version(settings.yade_command, settings.yade_version)


def _ran_with(record: dict[str, Any]) -> str:
    """The YADE version a child ran with: GRAINLAB_YADE_VERSION when set (as the worker reports it to
    the fleet), else the child's own word in its record (its yade.config.version, the string the
    launcher's --version prints)."""
    return get_settings().yade_version or record.get("yade_version") or UNKNOWN


def child_threads(settings, mode: str) -> int:
    """OpenMP threads of a YADE child: ``prepare_threads`` for a preparation when set."""
    if mode == "prepare" and settings.prepare_threads:
        return settings.prepare_threads
    return settings.yade_threads


def _launch(kind_name: str, params: dict[str, Any], mode: str, specimen: Path, out_dir: Path,
            on_tick, checkpoints: Path | None = None) -> ChildOutcome:
    """Run the child; ``checkpoints``: the folder its run saves checkpoints into and resumes from."""
    settings = get_settings()
    kind = get_kind(kind_name)
    threads = child_threads(settings, mode)
    job = write_job(kind=kind, params=params, mode=mode, specimen_path=specimen, output_dir=out_dir, threads=threads,
                    checkpoint_dir=checkpoints, checkpoint_interval_s=settings.checkpoint_interval_s,
                    checkpoint_max_share=settings.checkpoint_max_share,
                    checkpoint_keep=checkpoints is not None)  # removed by _finish once the result is stored
    argv = command(kind=kind, job_path=job, threads=threads, launcher=settings.yade_command)
    return run_child([*isolation_prefix(), *argv], env=child_env(threads, settings.yade_allocator),
                     log_path=out_dir / "yade.log", time_limit_s=settings.case_time_limit_s, on_tick=on_tick,
                     interrupted=stopping.requested,
                     request_stop=(lambda: request_stop(out_dir)) if checkpoints else None)


@functools.lru_cache(maxsize=1)
def isolation_prefix() -> tuple[str, ...]:
    """How to give the YADE child a network namespace of its own.

    Run as a program, YADE's launcher opens an XMLRPC server on every interface (port 21000 and up;
    unauthenticated, its ``stop()`` pauses the simulation) and a Python prompt (port 9000 and up; any
    local user who guesses its 6-letter cookie runs code as the worker). simulations.runner.command
    starts a Python launcher so that it opens neither; a namespace keeps the servers of any other
    launcher out of reach. Without the privilege for it, the child runs without one.
    """
    if os.environ.get("GRAINLAB_CHILD_NETNS", "1") == "0":
        return ()
    for prefix in (("unshare", "--net", "--"), ("unshare", "--user", "--map-root-user", "--net", "--")):
        try:
            if subprocess.run([*prefix, "true"], capture_output=True, timeout=10).returncode == 0:
                return prefix
        except (OSError, subprocess.SubprocessError):
            continue
    if launcher_interpreter(get_settings().yade_command) is None:
        log.warning("cannot give YADE children a network namespace of their own, and their launcher is not a "
                    "Python script run quietly: their XMLRPC (21000+) and Python prompt (9000+) servers are reachable")
    return ()


def _status(progress: dict[str, Any] | None, started: float) -> tuple[float, dict[str, Any]]:
    if not progress:
        return 0.0, {}
    fraction = float(progress.get("fraction", 0.0))
    elapsed = time.monotonic() - started
    status = {k: progress[k] for k in ("iteration", "time", "phase", "resumed_from", "checkpoint")
              if progress.get(k) is not None}
    # a resumed attempt's pace counts from where it resumed
    done = fraction - float((progress.get("resumed_from") or {}).get("fraction") or 0.0)
    if done > 0.01:
        status["eta_s"] = round(elapsed * (1 - fraction) / done, 1)
    status["elapsed_s"] = round(elapsed, 1)
    return fraction, status


def run_case(case_id: int) -> None:
    """Run one queued case in a YADE child and store its result. Its runs share a checkpoint folder
    (files.case_checkpoints): an attempt resumes where the last one saved, and the folder goes when the
    case ends."""
    with session_scope() as session:
        try:
            case = case_store.get_case(session=session, case_id=case_id)
        except NotFound:
            return
        if case.state != "queued":
            return
        _leave_if_no_time(session, case)
        specimen = specimen_store.get_specimen(session=session, specimen_id=case.specimen_id)
        if specimen is None or specimen.state != "ready":
            need_prepare = specimen is not None and specimen.state == "pending"
            attempt = None
        else:
            need_prepare = False
            attempt = case_store.claim_case(session=session, case_id=case_id, worker=worker_name())
        if attempt is None:
            if need_prepare:
                dispatch.send_specimen(case.specimen_id, case.priority)
            return
        kind_name, params, specimen_rel = case.kind, dict(case.params), specimen.path
        attempt_id, number, case_hash = attempt.id, attempt.number, case.hash
        specimen_yade = (specimen.info or {}).get("yade_version")
    started = time.monotonic()
    try:
        out_dir = files.work_dir(f"case-{case_id:08d}-{number:03d}")
    except OSError as exc:  # the scratch area refused a write: fail with the reason, do not look "lost"
        _finish(case_id, attempt_id, "failed", reason=f"could not create the work directory: {exc}")
        return
    noted: dict[str, Any] = {}  # resumed_from and checkpoint as last stored on the attempt

    def marks(progress: dict[str, Any] | None) -> dict[str, Any]:
        """The child's resumed_from and newest checkpoint, when they changed since last stored."""
        fresh = {k: progress[k] for k in ("resumed_from", "checkpoint")
                 if progress and progress.get(k) and progress[k] != noted.get(k)}
        noted.update(fresh)
        return fresh

    def on_tick(progress: dict[str, Any] | None) -> bool:
        fraction, status = _status(progress, started)
        state = _beat(f"case {case_id}", lambda session: case_store.record_progress(
            session=session, case_id=case_id, attempt_id=attempt_id, progress=fraction, status=status,
            **marks(progress)), unreachable="running")
        return state == "running"

    try:
        outcome = _launch(kind_name, params, "run", files.resolve(specimen_rel), out_dir, on_tick,
                          checkpoints=files.case_checkpoints(case_id))
    except OSError as exc:
        _finish(case_id, attempt_id, "failed", reason=f"could not start YADE: {exc}")
        return
    _keep_log(out_dir, f"results/case-{case_id:08d}/attempt-{number:03d}.log")
    if outcome.progress:  # the checkpoint written as the child stopped comes after the last tick
        on_tick(outcome.progress)
    if outcome.interrupted:
        _requeue(case_id, attempt_id, "interrupted", outcome.reason(), out_dir)
    if outcome.timed_out:
        _after_time_limit(case_id, attempt_id, outcome.reason(), bool(noted.get("checkpoint")), out_dir)
    elif outcome.cancelled:
        _finish(case_id, attempt_id, "cancelled", reason="cancelled by request")
    elif not outcome.ok:
        _finish(case_id, attempt_id, "failed", reason=outcome.reason())
    else:
        _store_result(case_id, attempt_id, number, kind_name, params, case_hash, specimen_yade, out_dir)
    shutil.rmtree(out_dir, ignore_errors=True)


def _leave_if_no_time(session, case) -> None:
    """A worker with an end (a Slurm pilot's walltime, worker_ends_at) leaves a case it cannot finish in
    the time left, by the study's done cases, to another worker, and stops: its job ends early."""
    ends_at = get_settings().worker_ends_at
    expected = case_store.expected_duration_s(session=session, study_id=case.study_id) if ends_at else None
    if expected is None:
        return
    needed, left = expected * (1.0 - case.progress), ends_at - time.time()  # a resumed case needs only the rest
    if needed > left:
        log.info("case %s: needs about %.0f s, %.0f s left before this worker's end; left to another worker",
                 case.id, needed, left)
        os.kill(os.getppid(), signal.SIGTERM)  # the main process's warm shutdown: this worker takes no more
        raise stopping.Interrupted(f"{left:.0f} s left before the worker's end, about {needed:.0f} s needed")


def _requeue(case_id: int, attempt_id: int, outcome: str, reason: str, out_dir: Path) -> None:
    """An attempt ended through no fault of the case (``interrupted``: the worker's stop; ``timed_out``:
    the time limit, after a checkpoint): it is closed so, not as a failure, and the case is queued
    again at once, to resume from its checkpoints. After a stop its Celery message goes back to the
    queue (workers/stopping.py); after a time limit it is sent anew."""
    try:
        requeued = _stored(f"requeuing case {case_id}", lambda session: case_store.requeue_case(
            session=session, case_id=case_id, attempt_id=attempt_id, outcome=outcome, reason=reason))
    except UNREACHABLE as error:
        _gave_up(f"requeuing case {case_id}", attempt_id, error)
        requeued = None  # neither requeued nor refused: the sweep decides
    if requeued:
        log.info("case %s %s and requeued: %s", case_id, outcome, reason)
    elif requeued is not None:  # a stale attempt: another has the case now
        log.warning("case %s: attempt %s had already ended; not requeued (%s)", case_id, attempt_id, reason)
    shutil.rmtree(out_dir, ignore_errors=True)
    if outcome == "interrupted":
        raise stopping.Interrupted(reason)
    if requeued:
        dispatch.dispatch_queued({case_id})


def _after_time_limit(case_id: int, attempt_id: int, reason: str, wrote_checkpoint: bool, out_dir: Path) -> None:
    """A case stopped at case_time_limit_s goes on in a new attempt from its checkpoints; one whose
    attempts keep hitting the limit without writing one fails at the max_stalled_attempts-th."""
    settings = get_settings()
    with session_scope() as session:
        stalled = case_store.stalled_attempts(session=session, case_id=case_id) + (not wrote_checkpoint)
    if stalled >= settings.max_stalled_attempts:
        _finish(case_id, attempt_id, "failed",
                reason=f"{reason}; {stalled} attempt(s) hit case_time_limit_s ({settings.case_time_limit_s:g} s) "
                       "without writing a checkpoint to go on from")
        return
    _requeue(case_id, attempt_id, "timed_out", reason, out_dir)


def _store_result(case_id: int, attempt_id: int, number: int, kind_name: str, params: dict[str, Any],
                  case_hash: str, specimen_yade: str | None, out_dir: Path) -> None:
    try:
        arrays, meta = read_result(out_dir)
        attrs = dict(meta.get("attrs", {}))
        attrs["warnings"] = list(meta.get("warnings", []))
        attrs = get_kind(kind_name).with_derived(attrs, arrays, params)  # what the service computes from the curves
        ran_with = _ran_with(meta)
        provenance = {"yade_version": ran_with, "yade_threads": meta.get("threads", 0)}
        if specimen_yade and specimen_yade != ran_with:
            provenance["specimen_yade_version"] = specimen_yade
        case_hash = _filed_hash(kind_name, params, case_hash, ran_with, specimen_yade)
        ds = results.build_case_dataset(kind_name=kind_name, arrays=arrays, attrs=attrs, params=params,
                                        case_hash=case_hash, provenance=provenance)
        relative = files.case_result_path(case_id, number)
        checksum = results.write_dataset(relative, ds)
    except files.WriteRefused as exc:
        _finish(case_id, attempt_id, "failed", reason=f"result not stored: {exc}")
        return
    except (OSError, ValueError, KeyError) as exc:
        _finish(case_id, attempt_id, "failed", reason=f"the simulation's output is unusable: {exc}")
        return
    summary = {k: _scalar(v) for k, v in attrs.items() if _scalar(v) is not None}
    _finish(case_id, attempt_id, "done", result_path=relative, checksum=checksum, summary=summary,
            case_hash=case_hash)


def _filed_hash(kind_name: str, params: dict[str, Any], submitted: str, ran_with: str,
                specimen_yade: str | None) -> str:
    """The hash a finished case is filed under: that of the YADE versions that made it (the run's, and
    the specimen's when another YADE prepared it), whatever version it was submitted with
    (simulations/IDENTITY.md, "a mixed fleet")."""
    version = ran_with if specimen_yade in (None, ran_with) else f"{ran_with} on {specimen_yade}"
    kind = get_kind(kind_name)
    try:
        return kind.case_hash(kind.validate(params), yade_version=version)
    except ValidationError:  # the parameter model changed since: keep the identity it was submitted with
        return submitted


def _scalar(value: Any):
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)) and value == value and abs(value) != float("inf"):
        return value
    if isinstance(value, str) and len(value) < 500:
        return value
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return value
    return None


def _finish(case_id: int, attempt_id: int, outcome: str, **kwargs: Any) -> None:
    if kwargs.get("reason"):  # shown to every reader: no machine paths, tokens or YADE's cookie
        kwargs["reason"] = redact.log_text(kwargs["reason"], settings=get_settings())
    def close(session) -> tuple[bool, int | None]:
        closed = case_store.finish_case(session=session, case_id=case_id, attempt_id=attempt_id, outcome=outcome,
                                        **kwargs)
        return closed, trial_store.running_calibration_of(session=session, case_id=case_id) if closed else None

    try:
        closed, calibration = _stored(f"storing case {case_id} ({outcome})", close)
    except UNREACHABLE as error:
        _gave_up(f"storing case {case_id} ({outcome})", attempt_id, error)
        if kwargs.get("result_path"):  # no row will name it: the case's next attempt writes its own
            files.resolve(kwargs["result_path"]).unlink(missing_ok=True)
        return
    if not closed:  # a stale attempt (taken for lost, replaced): the case and its checkpoints are another's now
        log.warning("case %s: attempt %s had already ended; its late outcome (%s) is refused", case_id,
                    attempt_id, outcome)
        if kwargs.get("result_path"):
            files.resolve(kwargs["result_path"]).unlink(missing_ok=True)
        return
    shutil.rmtree(files.case_checkpoints(case_id), ignore_errors=True)  # the case is over: nothing resumes
    log.info("case %s %s %s", case_id, outcome, kwargs.get("reason") or "")
    if calibration is not None:  # its trial may be scored, and the next one proposed
        try:
            calibrate.advance(calibration)
        except Exception:  # noqa: BLE001 - the case is stored; the sweeper moves the calibration on later
            log.exception("calibration %s could not move on after case %s", calibration, case_id)


def _gave_up(what: str, attempt_id: int, error: Exception) -> None:
    """Past db_patience_s: the attempt is left running in the database, and once it answers again a sweep
    takes it for lost and queues the case anew, to resume from its checkpoints (kept for that)."""
    log.error("gave up %s after %.0f s (GRAINLAB_DB_PATIENCE_S) with the database unreachable (%s); attempt %s "
              "is left to a sweep, which queues the case again once the database answers", what,
              get_settings().db_patience_s, why_unreachable(error), attempt_id)


def _keep_log(out_dir: Path, relative: str) -> None:
    src = out_dir / "yade.log"
    if src.exists():
        try:
            files.atomic_write(relative, lambda tmp: shutil.copyfile(src, tmp))
        except files.WriteRefused:
            log.warning("could not keep the log of %s", relative)


def prepare_specimen(specimen_id: str) -> None:
    """Prepare a pending specimen once, store it, then queue the cases waiting on it."""
    settings = get_settings()
    with session_scope() as session:
        specimen = specimen_store.get_specimen(session=session, specimen_id=specimen_id)
        if specimen is None:
            return
        if specimen.state == "ready":
            won = False
        else:
            won = specimen_store.claim_specimen(session=session, specimen_id=specimen_id, worker=worker_name(),
                                                stale_after_s=settings.stale_after_s)
        kind_name, params = specimen.kind, dict(specimen.params)
    if not won:
        log.info("specimen %s: not preparing it here (already ready or claimed by another worker)", specimen_id)
        _dispatch_waiting(specimen_id)
        return
    log.info("specimen %s: PREPARING by %s", specimen_id, worker_name())
    try:
        out_dir = files.work_dir(f"specimen-{specimen_id}")
        target = out_dir / "specimen.yade.gz"
        target.unlink(missing_ok=True)
    except OSError as exc:  # the scratch area refused a write: fail the specimen (and its cases) with it
        with session_scope() as session:
            specimen_store.finish_specimen(session=session, specimen_id=specimen_id, ok=False,
                                           reason=f"could not create the work directory: {exc}")
        return

    started = time.monotonic()

    def on_tick(progress: dict[str, Any] | None) -> bool:
        """Beat, show progress on the waiting cases; stop when no case waits any more (all cancelled)."""
        fraction, status = _status(progress, started)

        def beat(session) -> bool:
            specimen_store.beat_specimen(session=session, specimen_id=specimen_id,
                                         status={**status, "phase": "prepare", "specimen_fraction": fraction})
            return specimen_store.still_wanted(session=session, specimen_id=specimen_id)
        return _beat(f"specimen {specimen_id}", beat, unreachable=True)

    try:
        outcome = _launch(kind_name, params, "prepare", target, out_dir, on_tick)
    except OSError as exc:
        outcome = ChildOutcome(returncode=None, tail=f"could not start YADE: {exc}")
    if outcome.interrupted:  # back to pending, not failed: the next worker prepares it
        with session_scope() as session:
            specimen_store.reset_specimen(session=session, specimen_id=specimen_id, reason=outcome.reason())
        shutil.rmtree(out_dir, ignore_errors=True)
        raise stopping.Interrupted(outcome.reason())
    if outcome.cancelled:  # nobody waits for it: back to pending, a later study prepares it afresh
        log.info("specimen %s: preparation stopped, no case waits on it", specimen_id)
        with session_scope() as session:
            specimen_store.reset_specimen(session=session, specimen_id=specimen_id,
                                          reason="preparation stopped: every case waiting on it was cancelled")
        shutil.rmtree(out_dir, ignore_errors=True)
        _dispatch_waiting(specimen_id)  # a case submitted meanwhile
        return
    ok, reason, relative, checksum, info = outcome.ok and target.exists(), None, None, None, {}
    if ok:
        relative = files.specimen_path(specimen_id)
        try:
            checksum = files.atomic_write(relative, lambda tmp: shutil.copyfile(target, tmp))
            info = read_specimen_info(out_dir)
            info["yade_version"] = _ran_with(info)  # the mixed-fleet rule reads it
        except files.WriteRefused as exc:
            ok, reason = False, f"specimen not stored: {exc}"
    else:
        reason = outcome.reason() if not outcome.ok else "YADE did not write the specimen"
    _stored(f"storing specimen {specimen_id}", lambda session: specimen_store.finish_specimen(
        session=session, specimen_id=specimen_id, ok=ok, path=relative, checksum=checksum, info=info,
        reason=reason and redact.log_text(reason, settings=settings)))
    shutil.rmtree(out_dir, ignore_errors=True)
    _dispatch_waiting(specimen_id)


def _dispatch_waiting(specimen_id: str) -> None:
    """Queue the cases that wait on this specimen (not every queued case: those are on the queue already)."""
    with session_scope() as session:
        waiting = {case_id for case_id, _ in specimen_store.cases_waiting_on(session=session,
                                                                              specimen_id=specimen_id)}
    if waiting:
        dispatch.dispatch_queued(waiting)

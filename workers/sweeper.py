"""Sweeping up after lost workers: requeue what they left running, re-send what the broker lost,
remove the checkpoints of cases that are over."""

from __future__ import annotations

import logging
import shutil
import time

from sqlalchemy import select

from core.config import Settings, get_settings
from storage import cases as case_store
from storage import files
from storage import specimens as specimen_store
from storage.db import UNREACHABLE, session_scope

from . import calibration, dispatch

log = logging.getLogger("grainlab.sweeper")
GAP_BEATS = 4  # sweeps come every 2 beats: a longer silence than this many beats is a gap
_reached_at: float | None = None  # monotonic: this process's last sweep that reached the database
_trusted_from = float("-inf")     # monotonic: from then on its sweeps may take silent attempts for lost


def sweep() -> None:
    """Return to the queue what lost workers left running; re-send what the broker lost."""
    global _reached_at
    settings = get_settings()
    try:
        _take_back_the_lost(settings)
    except UNREACHABLE:
        _reached_at = float("-inf")  # a gap: the next sweep that gets through waits before trusting
        raise
    drop_finished_checkpoints()
    if dispatch.broker_is_idle():
        sent = dispatch.dispatch_queued()
        if sent:
            log.info("sweeper: the broker queue was empty; re-sent %d queued task(s) from the database", sent)
    calibration.advance_running()  # one whose worker stopped before proposing its next trial goes on


def _take_back_the_lost(settings: Settings) -> None:
    """Requeue the attempts and preparations that stopped beating, once this process has reached the
    database at every sweep for stale_after_s. After a gap (a sweep that failed to reach it, or sweeps
    missed while the beat loop waited on Redis), the workers could not beat either, and are given that
    long to beat again before any is taken for lost."""
    global _reached_at, _trusted_from
    now = time.monotonic()
    with session_scope() as session:
        session.execute(select(1))  # raises while the database cannot be reached
    if _reached_at is not None and now - _reached_at > GAP_BEATS * settings.heartbeat_s:
        _trusted_from = now + settings.stale_after_s
        log.info("sweeper: the database was out of reach; nothing is taken for lost for %.0f s",
                 settings.stale_after_s)
    _reached_at = now
    if now < _trusted_from:
        return
    with session_scope() as session:
        for attempt in case_store.stale_attempts(session=session, older_than_s=settings.stale_after_s):
            lost = case_store.infra_failures(session=session, case_id=attempt.case_id)
            reason = f"worker {attempt.worker} stopped beating"
            if lost < settings.max_infra_retries:
                case_store.requeue_case(session=session, case_id=attempt.case_id, attempt_id=attempt.id,
                                        outcome="lost", reason=reason)
            else:
                case_store.finish_case(session=session, case_id=attempt.case_id, attempt_id=attempt.id,
                                       outcome="failed", reason=f"{reason}; lost {lost + 1} times, not retried")
        specimen_store.reset_stale(session=session, older_than_s=settings.stale_after_s)


def drop_finished_checkpoints() -> None:
    """The checkpoint folders of cases that are over (done, failed, cancelled while queued) or gone:
    a worker removes its case's when the case ends in its hands; these ended elsewhere."""
    folders = files.checkpoint_folders()
    if not folders:
        return
    with session_scope() as session:
        keep = case_store.unfinished(session=session, case_ids=set(folders))
    for case_id, folder in folders.items():
        if case_id not in keep:
            shutil.rmtree(folder, ignore_errors=True)

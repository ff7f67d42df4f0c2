"""Sweeping up after lost workers: requeue what they left running, re-send what the broker lost,
remove the checkpoints of cases that are over."""

from __future__ import annotations

import logging
import shutil

from core.config import get_settings
from storage import cases as case_store
from storage import files
from storage import specimens as specimen_store
from storage.db import session_scope

from . import calibration, dispatch

log = logging.getLogger("grainlab.sweeper")


def sweep() -> None:
    """Return to the queue what lost workers left running; re-send what the broker lost."""
    settings = get_settings()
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
    drop_finished_checkpoints()
    if dispatch.broker_is_idle():
        sent = dispatch.dispatch_queued()
        if sent:
            log.info("sweeper: the broker queue was empty; re-sent %d queued task(s) from the database", sent)
    calibration.advance_running()  # one whose worker stopped before proposing its next trial goes on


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

"""Cases and their attempts: the state machine the workers drive and the API reads.

Every transition is a conditional UPDATE, so two workers can never both claim a case. An attempt
writes only while it is running: one the sweeper took for lost (its worker cut off, say) and another
attempt replaced is fenced off, and its late progress and result are refused (docs/cluster.md).
"""

from __future__ import annotations

import statistics
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, selectinload

from .models import FINISHED, Attempt, Case, Specimen, Study, Trial, db_clock, db_now
from .studies import NotFound


def get_case(*, session: Session, case_id: int, with_attempts: bool = False) -> Case:
    query = select(Case).where(Case.id == case_id)
    if with_attempts:
        query = query.options(selectinload(Case.attempts))
    case = session.scalar(query)
    if case is None:
        raise NotFound(f"no case {case_id}")
    return case


def list_cases(*, session: Session, study_id: int, offset: int = 0, limit: int = 1000) -> tuple[list[Case], int]:
    total = session.scalar(select(func.count()).where(Case.study_id == study_id)) or 0
    rows = session.scalars(select(Case).where(Case.study_id == study_id).order_by(Case.id)
                           .options(selectinload(Case.attempts)).offset(offset).limit(limit)).all()
    return list(rows), total


def cases_updated_after(*, session: Session, study_id: int, after: datetime | None) -> list[Case]:
    """The study's cases updated after ``after`` (all of them when None), oldest update first, with
    their attempts; a range of the (study_id, updated_at) index."""
    query = select(Case).where(Case.study_id == study_id)
    if after is not None:
        query = query.where(Case.updated_at > after)
    return list(session.scalars(query.order_by(Case.updated_at, Case.id).options(selectinload(Case.attempts))))


def claim_case(*, session: Session, case_id: int, worker: str) -> Attempt | None:
    """Move a queued case to running and open an attempt; None when someone else has it."""
    won = session.execute(update(Case).where(Case.id == case_id, Case.state == "queued")
                          .values(state="running", progress=0.0, reason=None, updated_at=db_now()))
    if won.rowcount != 1:
        return None
    number = (session.scalar(select(func.max(Attempt.number)).where(Attempt.case_id == case_id)) or 0) + 1
    attempt = Attempt(case_id=case_id, number=number, worker=worker)
    session.add(attempt)
    session.flush()
    return attempt


def record_progress(*, session: Session, case_id: int, attempt_id: int, progress: float,
                    status: dict[str, Any], resumed_from: dict[str, Any] | None = None,
                    checkpoint: dict[str, Any] | None = None) -> str:
    """Store progress and a heartbeat, and where the attempt resumed from and its newest checkpoint
    when given; returns the case's state (so a runner sees a cancel)."""
    now = db_now()
    attempt: dict[str, Any] = {"heartbeat_at": now}
    if resumed_from is not None:
        attempt["resumed_from"] = resumed_from
    if checkpoint is not None:
        attempt["checkpoint"] = checkpoint
    if not _close_or_touch(session, attempt_id, attempt):  # fenced: its runner stops, as for a cancel
        return session.scalar(select(Attempt.outcome).where(Attempt.id == attempt_id)) or "lost"
    session.execute(update(Case).where(Case.id == case_id, Case.state == "running")
                    .values(progress=max(0.0, min(1.0, progress)), status=status, updated_at=now))
    return session.scalar(select(Case.state).where(Case.id == case_id)) or "cancelled"


def finish_case(*, session: Session, case_id: int, attempt_id: int, outcome: str, reason: str | None = None,
                result_path: str | None = None, checksum: str | None = None,
                summary: dict[str, Any] | None = None, case_hash: str | None = None) -> bool:
    """Close a running attempt and the case with it (a case cancelled meanwhile stays cancelled). A done
    case is filed under ``case_hash`` when given: the identity of what ran (simulations/IDENTITY.md).
    False, and nothing written, when the attempt had already ended (a stale attempt's late result)."""
    now = db_now()
    if not _close_or_touch(session, attempt_id, {"outcome": outcome, "reason": reason, "ended_at": now,
                                                 "heartbeat_at": now}):
        return False
    status = session.scalar(select(Case.status).where(Case.id == case_id)) or {}
    values: dict[str, Any] = {"state": outcome, "reason": reason, "updated_at": now,
                              "status": {k: v for k, v in status.items() if k != "eta_s"}}  # no time is left
    if outcome == "done":
        values.update(progress=1.0, result_path=result_path, checksum=checksum, summary=summary or {})
        if case_hash:
            values["hash"] = case_hash
    session.execute(update(Case).where(Case.id == case_id, Case.state == "running").values(**values))
    _invalidate_dataset(session, case_id)
    return True


def _close_or_touch(session: Session, attempt_id: int, values: dict[str, Any]) -> bool:
    """Write ``values`` on the attempt if it is still running; False when it has ended (the fence)."""
    won = session.execute(update(Attempt).where(Attempt.id == attempt_id, Attempt.outcome == "running")
                          .values(**values))
    return won.rowcount == 1


def requeue_case(*, session: Session, case_id: int, attempt_id: int, outcome: str, reason: str) -> bool:
    """Close an attempt that did not finish through no fault of the physics (``lost``: its worker
    stopped beating; ``interrupted``: its worker was stopping; ``timed_out``: stopped at the time limit
    after a checkpoint); the case waits again, with the reason, at the progress of the newest checkpoint
    of its attempts (where the next one resumes), else at 0. False, and nothing written, when the
    attempt had already ended (it finished as the sweeper found it stale, say)."""
    now = db_now()
    if not _close_or_touch(session, attempt_id, {"outcome": outcome, "reason": reason, "ended_at": now}):
        return False
    status = session.scalar(select(Case.status).where(Case.id == case_id)) or {}
    session.execute(update(Case).where(Case.id == case_id, Case.state == "running")
                    .values(state="queued", progress=resume_point(session=session, case_id=case_id),
                            reason=f"requeued: {reason}", updated_at=now,
                            status={k: v for k, v in status.items() if k != "eta_s"}))
    return True


def resume_point(*, session: Session, case_id: int) -> float:
    """The fraction of the case at the newest checkpoint its attempts wrote (0 without one)."""
    marks = session.scalars(select(Attempt.checkpoint).where(Attempt.case_id == case_id,
                                                              Attempt.checkpoint.is_not(None)))
    return max((float(m.get("fraction") or 0.0) for m in marks if m), default=0.0)


def stalled_attempts(*, session: Session, case_id: int) -> int:
    """Attempts stopped at the time limit that wrote no checkpoint (max_stalled_attempts)."""
    return session.scalar(select(func.count()).where(Attempt.case_id == case_id, Attempt.outcome == "timed_out",
                                                     Attempt.checkpoint.is_(None))) or 0


def infra_failures(*, session: Session, case_id: int) -> int:
    """Attempts lost with their worker (max_infra_retries); an ``interrupted`` one is not a failure."""
    return session.scalar(select(func.count()).where(Attempt.case_id == case_id, Attempt.outcome == "lost")) or 0


def cancel(*, session: Session, study_id: int | None = None, case_id: int | None = None) -> list[int]:
    """Cancel what has not finished; returns the ids of cases cancelled. Stored, so it survives restarts."""
    query = select(Case.id).where(Case.state.not_in(FINISHED))
    query = query.where(Case.study_id == study_id) if study_id is not None else query.where(Case.id == case_id)
    ids = list(session.scalars(query))
    if ids:
        session.execute(update(Case).where(Case.id.in_(ids), Case.state.not_in(FINISHED))
                        .values(state="cancelled", reason="cancelled by request", updated_at=db_now()))
    if study_id is not None:
        session.execute(update(Study).where(Study.id == study_id).values(cancel_requested=True))
        # a calibration proposes no more trials, and those in flight end with their cases
        session.execute(update(Study).where(Study.id == study_id, Study.calibration_state == "running")
                        .values(calibration_state="cancelled"))
        session.execute(update(Trial).where(Trial.study_id == study_id, Trial.state == "running")
                        .values(state="cancelled", reason="cancelled by request", updated_at=db_now()))
    return ids


def retry(*, session: Session, case_id: int) -> Case:
    """Put a failed or cancelled case back in the queue (its next run is a new attempt)."""
    case = get_case(session=session, case_id=case_id)
    if case.state not in ("failed", "cancelled"):
        raise ValueError(f"case {case_id} is {case.state}; only failed or cancelled cases can be retried")
    case.state, case.progress, case.reason, case.status = "queued", 0.0, None, {}
    specimen = session.get(Specimen, case.specimen_id) if case.specimen_id else None
    if specimen is not None and specimen.state == "failed":
        specimen.state, specimen.reason = "pending", None
    session.flush()
    return case


def _invalidate_dataset(session: Session, case_id: int) -> None:
    study_id = session.scalar(select(Case.study_id).where(Case.id == case_id))
    session.execute(update(Study).where(Study.id == study_id).values(dataset_key=None))


def expected_duration_s(*, session: Session, study_id: int) -> float | None:
    """The median wall time of the study's done cases, each the sum of its attempts' (a resumed case's
    included); None before any is done."""
    rows = session.execute(select(Attempt.case_id, Attempt.started_at, Attempt.ended_at)
                           .join(Case, Case.id == Attempt.case_id)
                           .where(Case.study_id == study_id, Case.state == "done", Case.cache_hit.is_(False),
                                  Attempt.ended_at.is_not(None)))
    walls: dict[int, float] = {}
    for case_id, started, ended in rows:
        walls[case_id] = walls.get(case_id, 0.0) + (ended - started).total_seconds()
    return statistics.median(walls.values()) if walls else None


def stale_attempts(*, session: Session, older_than_s: float) -> list[Attempt]:
    """Running attempts whose worker stopped beating, by the database's clock (as their beats are)."""
    limit = db_clock(session) - timedelta(seconds=older_than_s)
    return list(session.scalars(select(Attempt).where(Attempt.outcome == "running",
                                                      Attempt.heartbeat_at < limit)))


def queued_cases(*, session: Session, case_ids: set[int] | None = None) -> list[tuple[int, int, str | None, str]]:
    """(case id, priority, specimen id, specimen state) of queued cases (all, or those named), oldest first."""
    query = (select(Case.id, Case.priority, Case.specimen_id, Specimen.state)
             .outerjoin(Specimen, Specimen.id == Case.specimen_id).where(Case.state == "queued"))
    if case_ids is not None:
        query = query.where(Case.id.in_(case_ids))
    return [tuple(row) for row in session.execute(query.order_by(Case.id))]


def unfinished(*, session: Session, case_ids: set[int]) -> set[int]:
    """Those of ``case_ids`` that exist and have not finished (queued, preparing or running)."""
    if not case_ids:
        return set()
    return set(session.scalars(select(Case.id).where(Case.id.in_(case_ids), Case.state.not_in(FINISHED))))

"""Prepared specimens and layers: claimed by one worker, stored once, shared by cases."""

from __future__ import annotations

from datetime import timedelta
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from .models import Case, Specimen, db_clock, db_now


def get_specimen(*, session: Session, specimen_id: str) -> Specimen | None:
    return session.get(Specimen, specimen_id)


def claim_specimen(*, session: Session, specimen_id: str, worker: str, stale_after_s: float) -> bool:
    """Take the preparation of a pending specimen (or one whose preparer stopped beating)."""
    stale = db_clock(session) - timedelta(seconds=stale_after_s)
    won = session.execute(update(Specimen).where(
        Specimen.id == specimen_id,
        (Specimen.state == "pending") | ((Specimen.state == "preparing") & (Specimen.heartbeat_at < stale)),
    ).values(state="preparing", worker=worker, heartbeat_at=db_now(), reason=None))
    if won.rowcount != 1:
        return False
    session.execute(update(Case).where(Case.specimen_id == specimen_id, Case.state == "queued")
                    .values(state="preparing"))
    return True


def beat_specimen(*, session: Session, specimen_id: str, status: dict[str, Any] | None = None) -> None:
    """Heartbeat of a preparation; ``status`` (phase, fraction, ETA) is shown on the cases waiting on it."""
    session.execute(update(Specimen).where(Specimen.id == specimen_id).values(heartbeat_at=db_now()))
    if status is not None:
        session.execute(update(Case).where(Case.specimen_id == specimen_id, Case.state == "preparing")
                        .values(status=status))


def finish_specimen(*, session: Session, specimen_id: str, ok: bool, path: str | None = None,
                    checksum: str | None = None, info: dict[str, Any] | None = None,
                    reason: str | None = None) -> None:
    values: dict[str, Any] = {"state": "ready" if ok else "failed", "reason": reason, "heartbeat_at": db_now()}
    if ok:
        values.update(path=path, checksum=checksum, info=info or {})
    session.execute(update(Specimen).where(Specimen.id == specimen_id).values(**values))
    waiting = update(Case).where(Case.specimen_id == specimen_id, Case.state.in_(("queued", "preparing")))
    if ok:
        session.execute(waiting.values(state="queued"))
    else:
        session.execute(waiting.values(state="failed", reason=f"specimen preparation failed: {reason}"))


def reset_specimen(*, session: Session, specimen_id: str, reason: str) -> None:
    """Forget a specimen whose file is gone or corrupt, so it is prepared again."""
    session.execute(update(Specimen).where(Specimen.id == specimen_id)
                    .values(state="pending", path=None, checksum=None, reason=reason))
    session.execute(update(Case).where(Case.specimen_id == specimen_id, Case.state == "preparing")
                    .values(state="queued"))


def still_wanted(*, session: Session, specimen_id: str) -> bool:
    """Whether any case still waits on this specimen (queued or preparing)."""
    return session.scalar(select(Case.id).where(Case.specimen_id == specimen_id,
                                                Case.state.in_(("queued", "preparing"))).limit(1)) is not None


def cases_waiting_on(*, session: Session, specimen_id: str) -> list[tuple[int, int]]:
    return list(session.execute(select(Case.id, Case.priority)
                                .where(Case.specimen_id == specimen_id, Case.state == "queued")))


def reset_stale(*, session: Session, older_than_s: float) -> list[str]:
    """Specimens whose preparer stopped beating go back to pending (their cases to queued)."""
    limit = db_clock(session) - timedelta(seconds=older_than_s)
    ids = list(session.scalars(select(Specimen.id).where(Specimen.state == "preparing",
                                                         Specimen.heartbeat_at < limit)))
    for specimen_id in ids:
        reset_specimen(session=session, specimen_id=specimen_id, reason="preparer stopped beating")
    return ids

"""A calibration's trials: stored as proposed, scored as their cases finish (workers/calibration.py)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel
from sqlalchemy import select
from sqlalchemy.orm import Session

from .models import Case, Study, Trial, db_now
from .studies import add_cases


def list_trials(*, session: Session, study_id: int) -> list[Trial]:
    return list(session.scalars(select(Trial).where(Trial.study_id == study_id).order_by(Trial.number)))


def running_calibration_of(*, session: Session, case_id: int) -> int | None:
    """The id of the running calibration this case is a trial case of; None for any other case."""
    return session.scalar(select(Study.id).join(Case, Case.study_id == Study.id)
                          .where(Case.id == case_id, Study.calibration_state == "running"))


def _by_trial(rows) -> dict[int, list]:
    """(item, point) rows grouped by the point's trial number, in row order; rows without one are left out."""
    out: dict[int, list] = {}
    for item, point in rows:
        number = (point or {}).get("trial")
        if isinstance(number, int):
            out.setdefault(number, []).append(item)
    return out


def trial_case_ids(*, session: Session, study_id: int) -> dict[int, list[int]]:
    """Each trial's case ids (by trial number), reading ids and points alone."""
    return _by_trial(session.execute(select(Case.id, Case.point).where(Case.study_id == study_id).order_by(Case.id)))


def trial_cases(*, session: Session, study_id: int) -> dict[int, list[Case]]:
    """Each trial's cases (by trial number), in target order."""
    cases = session.scalars(select(Case).where(Case.study_id == study_id).order_by(Case.id))
    return _by_trial((case, case.point) for case in cases)


def add_trial(*, session: Session, study: Study, number: int, values: dict[str, Any], cases: list[BaseModel],
              points: list[dict[str, Any]], yade_version: str) -> tuple[Trial, list[Case]]:
    """Store trial ``number`` and its cases (hashed, sharing specimens, reusing finished twins as any case).
    Raises sqlalchemy's IntegrityError when another process stored that number first."""
    trial = Trial(study_id=study.id, number=number, params=values, state="running", parts=[])
    session.add(trial)
    session.flush()  # the unique (study, number) is checked here, before any case is added
    added = add_cases(session=session, study=study, cases=cases, points=points, yade_version=yade_version,
                      rerun=bool(study.spec.get("rerun")))
    return trial, added


def refused_trial(*, session: Session, study: Study, number: int, values: dict[str, Any], reason: str) -> Trial:
    """Store trial ``number`` as failed without cases: its values make no valid case."""
    trial = Trial(study_id=study.id, number=number, params=values, state="failed", parts=[], reason=reason)
    session.add(trial)
    session.flush()
    return trial


def score(*, session: Session, trial: Trial, state: str, misfit: float | None = None,
          parts: list[Any] | None = None, reason: str | None = None) -> bool:
    """Record a trial's state and score; True when anything changed."""
    fresh = (state, misfit, parts if parts is not None else [], reason)
    if (trial.state, trial.misfit, trial.parts, trial.reason) == fresh:
        return False
    trial.state, trial.misfit, trial.parts, trial.reason = fresh
    trial.updated_at = db_now()
    return True

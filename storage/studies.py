"""Studies: creating them with their cases (reusing finished twins), listing, counting."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel
from sqlalchemy import Integer, false, func, select
from sqlalchemy.orm import Session

from simulations import get_kind

from .models import FINISHED, Case, Specimen, Study, Trial


class NotFound(LookupError):
    """No such study, case or specimen."""


def create_study(*, session: Session, spec: dict[str, Any], kind_name: str, swept: list[str],
                 cases: list[BaseModel], yade_version: str, rerun: bool = False, priority: int = 0) -> Study:
    """Store a study and its cases, hashed with the YADE version expected to run them. A case whose
    identical twin is done is finished at once (cache hit). A calibration starts with no case: its
    trials add theirs (workers/calibration.py)."""
    study = Study(name=spec["name"], kind=kind_name, spec=spec, swept=swept, priority=priority,
                  calibration_state="running" if spec.get("calibrate") else None)
    session.add(study)
    add_cases(session=session, study=study, cases=cases, points=None, yade_version=yade_version, rerun=rerun)
    return study


def add_cases(*, session: Session, study: Study, cases: list[BaseModel], points: list[dict[str, Any]] | None,
              yade_version: str, rerun: bool = False) -> list[Case]:
    """Add cases to a study, sharing specimens and finishing at once those whose twin is done.
    ``points``: each case's point, else its values of the study's swept parameters."""
    kind = get_kind(study.kind)
    hashes = [kind.case_hash(p, yade_version=yade_version) for p in cases]
    twins: dict[str, Case] = {}
    if not rerun:
        rows = session.scalars(select(Case).where(Case.hash.in_(set(hashes)), Case.state == "done",
                                                  Case.cache_hit.is_(False)).order_by(Case.id))
        for row in rows:
            twins.setdefault(row.hash, row)
    specimen_ids = [kind.specimen_hash(p, yade_version=yade_version) for p in cases]
    specimens = {sp.id: sp for sp in session.scalars(select(Specimen).where(Specimen.id.in_(set(specimen_ids))))}
    added = []
    for i, (params, case_hash, specimen_id) in enumerate(zip(cases, hashes, specimen_ids)):
        values = params.model_dump(mode="json")
        specimen = specimens.get(specimen_id)
        if specimen is None:
            specimen = specimens[specimen_id] = Specimen(id=specimen_id, kind=study.kind, params=values)
            session.add(specimen)
        elif specimen.state == "failed":
            specimen.state, specimen.reason, specimen.params = "pending", None, values
        point = points[i] if points is not None else {name: values[name] for name in study.swept}
        case = Case(study=study, kind=study.kind, hash=case_hash, params=values, point=point,
                    specimen_id=specimen_id, priority=study.priority, attempts=[])
        twin = twins.get(case_hash)
        if twin is not None:
            case.state, case.progress, case.cache_hit, case.source_case_id = "done", 1.0, True, twin.id
            case.summary, case.result_path, case.checksum = twin.summary, twin.result_path, twin.checksum
        session.add(case)
        added.append(case)
    session.flush()
    return added


def get_study(*, session: Session, study_id: int) -> Study:
    study = session.get(Study, study_id)
    if study is None:
        raise NotFound(f"no study {study_id}")
    return study


def list_studies(*, session: Session, offset: int = 0, limit: int = 50, kind: str | None = None,
                 state: str | None = None, name: str | None = None) -> tuple[list[Study], int]:
    """Newest first, with the total matching count (for pagination)."""
    query = select(Study)
    if kind:
        query = query.where(Study.kind == kind)
    if name:
        query = query.where(Study.name.contains(name))
    if state:
        query = query.where((Study.calibration_state.is_(None) & Study.id.in_(_study_ids_in_state(state)))
                            | _calibrations_in_state(state))
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.scalars(query.order_by(Study.id.desc()).offset(offset).limit(limit)).all()
    return list(rows), total


def _study_ids_in_state(state: str):
    """A subquery of study ids whose aggregate state is ``state``."""
    per = select(Case.study_id.label("sid"), func.count().label("n"),
                 func.sum((Case.state == "done").cast(Integer)).label("done"),
                 func.sum((Case.state == "failed").cast(Integer)).label("failed"),
                 func.sum((Case.state == "cancelled").cast(Integer)).label("cancelled"),
                 func.sum(Case.state.in_(("running", "preparing")).cast(Integer)).label("active"),
                 ).group_by(Case.study_id).subquery()
    cond = {
        "done": per.c.done == per.c.n,
        "failed": (per.c.failed > 0) & (per.c.done + per.c.failed + per.c.cancelled == per.c.n),
        "cancelled": (per.c.cancelled > 0) & (per.c.failed == 0) & (per.c.done + per.c.cancelled == per.c.n),
        "running": per.c.active > 0,
        "queued": (per.c.active == 0) & (per.c.done + per.c.failed + per.c.cancelled < per.c.n),
    }.get(state)
    if cond is None:
        return select(per.c.sid).where(False)
    return select(per.c.sid).where(cond)


def _calibrations_in_state(state: str):
    """Calibrations whose state, as api.views.study_public gives it, is ``state``: their own state, a
    running one "queued" until one of its cases has left the queue."""
    left_queue = select(Case.study_id).where(Case.state != "queued")
    if state in ("done", "failed", "cancelled"):
        return Study.calibration_state == state
    if state == "running":
        return (Study.calibration_state == "running") & Study.id.in_(left_queue)
    if state == "queued":
        return (Study.calibration_state == "running") & Study.id.not_in(left_queue)
    return false()


def case_counts(*, session: Session, study_ids: list[int]) -> dict[int, dict[str, Any]]:
    """Per study: counts of cases by state and summed progress, in one query.

    A done case counts whole; a failed or cancelled one as far as it got, so a study cancelled
    before it ran is at 0, not at 100 %."""
    rows = session.execute(select(Case.study_id, Case.state, func.count(), func.sum(Case.progress))
                           .where(Case.study_id.in_(study_ids)).group_by(Case.study_id, Case.state))
    out: dict[int, dict[str, Any]] = {sid: {"counts": {}, "progress_sum": 0.0, "total": 0} for sid in study_ids}
    for sid, state, n, progress in rows:
        entry = out[sid]
        entry["counts"][state] = n
        entry["total"] += n
        entry["progress_sum"] += 1.0 * n if state == "done" else float(progress or 0.0)
    return out


def study_version(*, session: Session, study_id: int) -> tuple | None:
    """Changes whenever any of the study's cases changes (state, progress, summary): the
    latest update time and the number of cases, read off one index; and a calibration's trials and state.
    None when there is no such study."""
    latest, n = session.execute(select(func.max(Case.updated_at), func.count())
                                .where(Case.study_id == study_id)).one()
    # a calibration also changes when a trial is scored or it concludes
    row = session.execute(select(func.max(Trial.updated_at), Study.calibration_state)
                          .select_from(Study).outerjoin(Trial, Trial.study_id == Study.id)
                          .where(Study.id == study_id).group_by(Study.calibration_state)).one_or_none()
    if row is None:
        return None
    scored, state = row
    return (latest.isoformat() if latest else None, n, scored.isoformat() if scored else None, state)


def aggregate_state(counts: dict[str, int], total: int) -> str:
    """One word for a study from the states of its cases."""
    finished = sum(counts.get(s, 0) for s in FINISHED)
    if total and counts.get("done", 0) == total:
        return "done"
    if counts.get("running", 0) or counts.get("preparing", 0):
        return "running"
    if total and finished == total:
        return "failed" if counts.get("failed", 0) else "cancelled"
    return "queued"

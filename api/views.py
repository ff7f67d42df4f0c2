"""Storage rows to public shapes."""

from __future__ import annotations

from storage.models import Case, Study
from storage.studies import aggregate_state

from .schemas import CasePublic, StudyPublic


def case_public(case: Case) -> CasePublic:
    return CasePublic.model_validate(case)


def study_public(study: Study, counts: dict) -> StudyPublic:
    entry = counts.get(study.id, {"counts": {}, "total": 0, "progress_sum": 0.0})
    total = entry["total"]
    return StudyPublic(id=study.id, name=study.name, kind=study.kind, priority=study.priority,
                       state=aggregate_state(entry["counts"], total), counts=entry["counts"], total=total,
                       progress=round(entry["progress_sum"] / total, 4) if total else 0.0,
                       swept=list(study.swept), spec=study.spec, created_at=study.created_at)

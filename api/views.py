"""Storage rows to public shapes."""

from __future__ import annotations

from storage.models import Case, Study, Trial
from storage.studies import aggregate_state

from .schemas import CalibrationPublic, CasePublic, StudyPublic, TrialPublic


def case_public(case: Case) -> CasePublic:
    return CasePublic.model_validate(case)


def study_public(study: Study, counts: dict, trials: list[Trial] | None = None,
                 trial_cases: dict[int, list[int]] | None = None) -> StudyPublic:
    """A study as the API shows it; a calibration's ``trials`` (and their cases) give its detail."""
    entry = counts.get(study.id, {"counts": {}, "total": 0, "progress_sum": 0.0})
    total, state = entry["total"], aggregate_state(entry["counts"], entry["total"])
    calibration = None
    if study.calibration_state is not None:
        # a calibration is as far as its trial budget: the cases of trials not yet proposed count as 0
        block = study.spec["calibrate"]
        total = max(total, block["trials"] * len(block["target"]))
        state = study.calibration_state
        if state == "running":
            busy = sum(n for s, n in entry["counts"].items() if s != "queued")
            state = "running" if busy else "queued"
        if trials is not None:
            calibration = calibration_public(study, trials, trial_cases or {})
    progress = 1.0 if state == "done" else round(entry["progress_sum"] / total, 4) if total else 0.0
    return StudyPublic(id=study.id, name=study.name, kind=study.kind, priority=study.priority,
                       state=state, counts=entry["counts"], total=total, progress=progress,
                       swept=list(study.swept), spec=study.spec, created_at=study.created_at,
                       calibration=calibration)


def calibration_public(study: Study, trials: list[Trial], trial_cases: dict[int, list[int]]) -> CalibrationPublic:
    block = study.spec["calibrate"]
    history = [TrialPublic(number=t.number, params=t.params, state=t.state, misfit=t.misfit, parts=t.parts or [],
                           reason=t.reason, cases=trial_cases.get(t.number, [])) for t in trials]
    scored = [t for t in history if t.state == "done" and t.misfit is not None]
    counts: dict[str, int] = {}
    for t in history:
        counts[t.state] = counts.get(t.state, 0) + 1
    info = study.calibration_info or {}
    return CalibrationPublic(state=study.calibration_state, method=block.get("method", "tpe"),
                             trials=block["trials"], parallel=block.get("parallel"), proposed=len(history),
                             counts=counts, best=min(scored, key=lambda t: (t.misfit, t.number), default=None),
                             history=history, importance=info.get("importance"), reason=info.get("reason"))

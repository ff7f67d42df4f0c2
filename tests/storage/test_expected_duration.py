"""storage.cases.expected_duration_s, what a Slurm pilot weighs against its time left: the median over
a study's done cases of each one's attempts' wall time, a resumed case's attempts summed."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import update

from simulations.study import StudySpec, expand
from storage import cases as case_store
from storage.db import session_scope
from storage.models import Attempt
from storage.studies import create_study


def _attempt(session, case_id: int, wall_s: float, outcome: str) -> None:
    attempt = case_store.claim_case(session=session, case_id=case_id, worker="w:1")
    if outcome == "done":
        case_store.finish_case(session=session, case_id=case_id, attempt_id=attempt.id, outcome="done")
    else:
        case_store.requeue_case(session=session, case_id=case_id, attempt_id=attempt.id, outcome=outcome,
                                reason="the job's end")
    session.expire_all()
    started = session.get(Attempt, attempt.id).started_at
    session.execute(update(Attempt).where(Attempt.id == attempt.id)
                    .values(ended_at=started + timedelta(seconds=wall_s)))


def test_the_median_of_the_done_cases_each_summed_over_its_attempts(settings_env):
    spec = StudySpec.model_validate({"name": "walls", "kind": "triaxial", "base": {"n_particles": 300},
                                     "sweep": {"grid": {"beta_r": [0.0, 0.1, 0.2, 0.3]}}})
    with session_scope() as s:
        study = create_study(session=s, spec=spec.model_dump(mode="json"), kind_name="triaxial",
                             swept=spec.swept(), cases=expand(spec), rerun=False, yade_version="2023.02a")
        ids = [c.id for c in study.cases]
        assert case_store.expected_duration_s(session=s, study_id=study.id) is None  # nothing done yet
        _attempt(s, ids[0], 100.0, "done")
        _attempt(s, ids[1], 30.0, "interrupted")   # stopped at a job's end, then resumed to the end
        _attempt(s, ids[1], 50.0, "done")
        _attempt(s, ids[2], 300.0, "done")
        _attempt(s, ids[3], 999.0, "interrupted")  # not done: not counted
        assert case_store.expected_duration_s(session=s, study_id=study.id) == 100.0  # median of 100, 80, 300

"""Fencing by attempt, on SQLite and PostgreSQL: an attempt the sweeper took for lost and another attempt
replaced cannot write any more; its late progress, result or requeue is refused and leaves the case as
the live attempt made it."""

from __future__ import annotations

from simulations.study import StudySpec, expand
from storage import cases as case_store
from storage.db import session_scope
from storage.studies import create_study


def _case(session) -> int:
    spec = StudySpec.model_validate({"name": "fence", "kind": "triaxial", "base": {"n_particles": 300}})
    study = create_study(session=session, spec=spec.model_dump(mode="json"), kind_name="triaxial",
                         swept=spec.swept(), cases=expand(spec), rerun=False, yade_version="2023.02a")
    return study.cases[0].id


def _lost_and_replaced(session, case_id: int) -> tuple[int, int]:
    """Attempt 1 on worker a, taken for lost by a sweep; attempt 2 on worker b: (stale id, live id)."""
    stale = case_store.claim_case(session=session, case_id=case_id, worker="worker-a:1").id
    assert case_store.requeue_case(session=session, case_id=case_id, attempt_id=stale, outcome="lost",
                                   reason="worker worker-a:1 stopped beating")
    live = case_store.claim_case(session=session, case_id=case_id, worker="worker-b:1").id
    return stale, live


def test_a_stale_attempts_late_result_does_not_overwrite_the_live_one(settings_env):
    with session_scope() as s:
        cid = _case(s)
        stale, live = _lost_and_replaced(s, cid)
    with session_scope() as s:  # the cut-off worker comes back: its progress is refused, and it is told
        assert case_store.record_progress(session=s, case_id=cid, attempt_id=stale, progress=0.9,
                                          status={"phase": "shear"}) == "lost"
        assert case_store.record_progress(session=s, case_id=cid, attempt_id=live, progress=0.3,
                                          status={"phase": "shear"}) == "running"
    with session_scope() as s:  # its result, while the live attempt runs
        assert not case_store.finish_case(session=s, case_id=cid, attempt_id=stale, outcome="done",
                                          result_path="results/case-00000001/attempt-001.nc", checksum="stale",
                                          summary={"peak_deviatoric_stress": 1.0})
    with session_scope() as s:
        case = case_store.get_case(session=s, case_id=cid, with_attempts=True)
        assert (case.state, case.progress, case.result_path) == ("running", 0.3, None)
        assert [a.outcome for a in case.attempts] == ["lost", "running"]
        assert case_store.finish_case(session=s, case_id=cid, attempt_id=live, outcome="done",
                                      result_path="results/case-00000001/attempt-002.nc", checksum="live",
                                      summary={"peak_deviatoric_stress": 2.0})
    with session_scope() as s:  # and after the live one finished: no second done attempt, no other file
        assert not case_store.finish_case(session=s, case_id=cid, attempt_id=stale, outcome="done",
                                          result_path="results/case-00000001/attempt-001.nc", checksum="stale")
        assert not case_store.finish_case(session=s, case_id=cid, attempt_id=stale, outcome="failed",
                                          reason="late failure")
    with session_scope() as s:
        case = case_store.get_case(session=s, case_id=cid, with_attempts=True)
        assert (case.state, case.checksum, case.summary) == ("done", "live", {"peak_deviatoric_stress": 2.0})
        assert case.result_path.endswith("attempt-002.nc")
        assert [(a.worker, a.outcome) for a in case.attempts] == [("worker-a:1", "lost"), ("worker-b:1", "done")]


def test_a_sweep_does_not_requeue_an_attempt_that_finished_meanwhile(settings_env):
    """The sweeper read an attempt as stale just as its worker stored the result: the result stands."""
    with session_scope() as s:
        cid = _case(s)
        attempt = case_store.claim_case(session=s, case_id=cid, worker="worker-a:1").id
        assert case_store.finish_case(session=s, case_id=cid, attempt_id=attempt, outcome="done",
                                      result_path="results/case-00000001/attempt-001.nc", checksum="abc")
    with session_scope() as s:
        assert not case_store.requeue_case(session=s, case_id=cid, attempt_id=attempt, outcome="lost",
                                           reason="worker worker-a:1 stopped beating")
    with session_scope() as s:
        case = case_store.get_case(session=s, case_id=cid, with_attempts=True)
        assert case.state == "done" and [a.outcome for a in case.attempts] == ["done"]
        assert case_store.infra_failures(session=s, case_id=cid) == 0


def test_a_stale_attempt_is_refused_after_a_cancel_too(settings_env):
    """A cancel leaves the running attempt to close itself (as cancelled); once lost, it cannot."""
    with session_scope() as s:
        cid = _case(s)
        attempt = case_store.claim_case(session=s, case_id=cid, worker="worker-a:1").id
        case_store.cancel(session=s, case_id=cid)
    with session_scope() as s:
        assert case_store.record_progress(session=s, case_id=cid, attempt_id=attempt, progress=0.5,
                                          status={}) == "cancelled"
        assert case_store.finish_case(session=s, case_id=cid, attempt_id=attempt, outcome="cancelled")
        assert not case_store.finish_case(session=s, case_id=cid, attempt_id=attempt, outcome="done")
    with session_scope() as s:
        case = case_store.get_case(session=s, case_id=cid, with_attempts=True)
        assert case.state == "cancelled" and [a.outcome for a in case.attempts] == ["cancelled"]

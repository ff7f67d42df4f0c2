"""The worker's side of fencing by attempt (no YADE): a stale attempt's late result is refused, its file
deleted, and the case's checkpoints, which its replacement resumes from, are left alone."""

from __future__ import annotations

from pathlib import Path

from simulations.study import StudySpec, expand
from storage import cases as case_store
from storage import files
from storage.db import session_scope
from storage.studies import create_study


def _stale_and_live(session) -> tuple[int, int, int]:
    spec = StudySpec.model_validate({"name": "fence", "kind": "triaxial", "base": {"n_particles": 300}})
    case_id = create_study(session=session, spec=spec.model_dump(mode="json"), kind_name="triaxial",
                           swept=spec.swept(), cases=expand(spec), rerun=False, yade_version="2023.02a").cases[0].id
    stale = case_store.claim_case(session=session, case_id=case_id, worker="worker-a:1").id
    case_store.requeue_case(session=session, case_id=case_id, attempt_id=stale, outcome="lost", reason="lost")
    live = case_store.claim_case(session=session, case_id=case_id, worker="worker-b:1").id
    return case_id, stale, live


def test_a_stale_attempts_result_file_goes_and_the_live_checkpoints_stay(settings_env):
    from workers.execute import _finish

    with session_scope() as s:
        case_id, stale, live = _stale_and_live(s)
    relative = files.case_result_path(case_id, 1)
    files.atomic_write(relative, lambda tmp: Path(tmp).write_bytes(b"late result"))
    checkpoints = files.case_checkpoints(case_id)
    checkpoints.mkdir(parents=True)
    (checkpoints / "live-checkpoint").write_bytes(b"state")

    _finish(case_id, stale, "done", result_path=relative, checksum="late", summary={"peak_deviatoric_stress": 1.0})
    assert not files.resolve(relative).exists()
    assert (checkpoints / "live-checkpoint").exists()
    with session_scope() as s:
        case = case_store.get_case(session=s, case_id=case_id, with_attempts=True)
        assert (case.state, case.result_path) == ("running", None)
        assert [a.outcome for a in case.attempts] == ["lost", "running"]

    _finish(case_id, live, "done", result_path=files.case_result_path(case_id, 2), checksum="live", summary={})
    assert not checkpoints.exists()  # the live attempt's end is the case's: its checkpoints go
    with session_scope() as s:
        assert case_store.get_case(session=s, case_id=case_id).checksum == "live"

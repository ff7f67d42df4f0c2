"""Storage on SQLite and PostgreSQL: studies, cache hits, exclusive claims, cancel, retry, files."""

from __future__ import annotations

import numpy as np
import pytest

from simulations import TRIAXIAL
from simulations.study import StudySpec, expand
from storage import cases as case_store
from storage import files, results
from storage import specimens as specimen_store
from storage.db import session_scope
from storage.studies import case_counts, create_study, list_studies
from tests.cf import assert_case_file, cf_problems, units_problems


def _study(session, beta=(0.0, 0.2), rerun=False):
    spec = StudySpec.model_validate({"name": "s", "kind": "triaxial", "base": {"n_particles": 300},
                                     "sweep": {"grid": {"beta_r": list(beta)}}, "rerun": rerun})
    return create_study(session=session, spec=spec.model_dump(mode="json"), kind_name="triaxial",
                        swept=spec.swept(), cases=expand(spec), rerun=rerun, yade_version="2023.02a")


def _finish_done(session, case_id):
    attempt = case_store.claim_case(session=session, case_id=case_id, worker="w1")
    case_store.finish_case(session=session, case_id=case_id, attempt_id=attempt.id, outcome="done",
                           result_path="results/x.nc", checksum="abc", summary={"peak_deviatoric_stress": 1.0})


def test_create_list_and_count(settings_env):
    with session_scope() as s:
        study = _study(s)
        sid = study.id
        assert [c.point for c in study.cases] == [{"beta_r": 0.0}, {"beta_r": 0.2}]
        assert len({c.specimen_id for c in study.cases}) == 1  # β_r does not change the specimen
    with session_scope() as s:
        rows, total = list_studies(session=s)
        assert total == 1 and rows[0].id == sid
        assert case_counts(session=s, study_ids=[sid])[sid]["counts"] == {"queued": 2}
        assert list_studies(session=s, state="queued")[1] == 1
        assert list_studies(session=s, state="done")[1] == 0


def test_a_case_is_claimed_once(settings_env):
    with session_scope() as s:
        cid = _study(s).cases[0].id
    with session_scope() as s:
        assert case_store.claim_case(session=s, case_id=cid, worker="w1") is not None
    with session_scope() as s:
        assert case_store.claim_case(session=s, case_id=cid, worker="w2") is None


def test_finished_twin_is_reused_unless_rerun(settings_env):
    with session_scope() as s:
        first = _study(s)
        _finish_done(s, first.cases[0].id)
    with session_scope() as s:
        again = _study(s, beta=(0.0,))
        assert again.cases[0].cache_hit and again.cases[0].state == "done"
        assert again.cases[0].source_case_id == first.cases[0].id
        assert again.cases[0].summary == {"peak_deviatoric_stress": 1.0}
        forced = _study(s, beta=(0.0,), rerun=True)
        assert not forced.cases[0].cache_hit and forced.cases[0].state == "queued"


def test_cancel_is_stored_and_retry_makes_a_new_attempt(settings_env):
    with session_scope() as s:
        study = _study(s)
        sid, (c1, c2) = study.id, [c.id for c in study.cases]
        attempt = case_store.claim_case(session=s, case_id=c1, worker="w1")
        attempt_id = attempt.id
    with session_scope() as s:
        assert sorted(case_store.cancel(session=s, study_id=sid)) == [c1, c2]
    with session_scope() as s:  # the worker's late report does not undo the cancel
        assert case_store.record_progress(session=s, case_id=c1, attempt_id=attempt_id, progress=0.5,
                                          status={}) == "cancelled"
        case_store.finish_case(session=s, case_id=c1, attempt_id=attempt_id, outcome="cancelled")
    with session_scope() as s:
        case_store.retry(session=s, case_id=c1)
        with pytest.raises(ValueError):
            case_store.retry(session=s, case_id=c1)  # queued now, not retryable
    with session_scope() as s:
        assert case_store.claim_case(session=s, case_id=c1, worker="w1").number == 2


def test_progress_counts_what_ran_not_what_was_cancelled(settings_env):
    """A cancelled or failed case counts as far as it got (a done one whole): a study cancelled
    before it ran is at 0, not at 100 %."""
    with session_scope() as s:
        study = _study(s, beta=(0.0, 0.1, 0.2))
        sid, (c1, c2, _) = study.id, [c.id for c in study.cases]
        _finish_done(s, c1)
        attempt = case_store.claim_case(session=s, case_id=c2, worker="w1")
        case_store.record_progress(session=s, case_id=c2, attempt_id=attempt.id, progress=0.4, status={})
        case_store.cancel(session=s, study_id=sid)
    with session_scope() as s:
        entry = case_counts(session=s, study_ids=[sid])[sid]
        assert entry["counts"] == {"done": 1, "cancelled": 2}
        assert entry["progress_sum"] == pytest.approx(1.4)


def test_a_finished_case_keeps_its_last_status_but_no_time_left(settings_env):
    with session_scope() as s:
        cid = _study(s, beta=(0.0,)).cases[0].id
        attempt = case_store.claim_case(session=s, case_id=cid, worker="w1")
        case_store.record_progress(session=s, case_id=cid, attempt_id=attempt.id, progress=0.9,
                                   status={"phase": "shear", "eta_s": 2.0})
        case_store.finish_case(session=s, case_id=cid, attempt_id=attempt.id, outcome="done",
                               result_path="results/x.nc", checksum="abc", summary={})
    with session_scope() as s:
        assert case_store.get_case(session=s, case_id=cid).status == {"phase": "shear"}


def test_an_interrupted_attempt_requeues_its_case_and_is_no_infrastructure_failure(settings_env):
    with session_scope() as s:
        cid = _study(s, beta=(0.0,)).cases[0].id
        for outcome in ("interrupted", "interrupted", "lost"):
            attempt = case_store.claim_case(session=s, case_id=cid, worker="w1")
            case_store.record_progress(session=s, case_id=cid, attempt_id=attempt.id, progress=0.5,
                                       status={"phase": "shear", "eta_s": 9.0})
            case_store.requeue_case(session=s, case_id=cid, attempt_id=attempt.id, outcome=outcome,
                                    reason=f"{outcome} at 50 %")
            case = case_store.get_case(session=s, case_id=cid, with_attempts=True)
            # queued again at once, saying why, with no time left to show
            assert (case.state, case.progress, case.reason) == ("queued", 0.0, f"requeued: {outcome} at 50 %")
            assert case.status == {"phase": "shear"}
            s.expire_all()
        # only the lost attempt counts toward max_infra_retries
        assert case_store.infra_failures(session=s, case_id=cid) == 1
        assert [a.outcome for a in case_store.get_case(session=s, case_id=cid, with_attempts=True).attempts] == \
            ["interrupted", "interrupted", "lost"]


def test_specimen_is_claimed_once_and_releases_its_cases(settings_env):
    with session_scope() as s:
        study = _study(s)
        spec_id = study.cases[0].specimen_id
    with session_scope() as s:
        assert specimen_store.claim_specimen(session=s, specimen_id=spec_id, worker="a", stale_after_s=60)
    with session_scope() as s:
        assert not specimen_store.claim_specimen(session=s, specimen_id=spec_id, worker="b", stale_after_s=60)
        assert {c.state for c in case_store.list_cases(session=s, study_id=study.id)[0]} == {"preparing"}
        specimen_store.finish_specimen(session=s, specimen_id=spec_id, ok=True, path="specimens/x", checksum="c")
    with session_scope() as s:
        assert {c.state for c in case_store.list_cases(session=s, study_id=study.id)[0]} == {"queued"}


def _dataset(n=50):
    x = np.linspace(0, 0.1, n)
    arrays = {name: np.sin(x * (i + 1)) for i, name in enumerate(TRIAXIAL.outputs)}
    arrays["axial_strain"] = x
    arrays["time"] = 10 * x  # recorded beside the outputs: labelled from the kind's extras
    params = TRIAXIAL.validate({"n_particles": 300}).model_dump(mode="json")
    return results.build_case_dataset(kind_name="triaxial", arrays=arrays, attrs={"peak_deviatoric_stress": 2.0},
                                      params=params, case_hash="h", provenance={"yade_version": "test"})


def test_netcdf_round_trip_keeps_units_and_provenance(settings_env):
    ds = _dataset()
    checksum = results.write_dataset("results/t.nc", ds)
    assert checksum == files.sha256(files.resolve("results/t.nc"))
    back = results.open_dataset("results/t.nc")
    for name, var in {**TRIAXIAL.outputs, "time": TRIAXIAL.extras["time"]}.items():
        assert back[name].attrs["units"] == var.units and back[name].attrs["long_name"]
    np.testing.assert_allclose(back["deviatoric_stress"].values, ds["deviatoric_stress"].values)
    params = TRIAXIAL.validate({"n_particles": 300}).model_dump(mode="json")
    assert_case_file(back, TRIAXIAL, case_hash="h", params=params, yade=False)
    assert back.attrs["yade_version"] == "test" and back.attrs["peak_deviatoric_stress"] == 2.0
    assert cf_problems(files.resolve("results/t.nc")) == [] and units_problems(back) == []


def test_refused_write_leaves_no_partial_file(settings_env):
    # A data directory that cannot take the file (here a plain file stands where a folder must be;
    # a chmod would not stop root, which CI runs as).
    blocker = files.resolve("results/blocked")
    blocker.parent.mkdir(parents=True, exist_ok=True)
    blocker.write_text("not a folder")
    with pytest.raises(files.WriteRefused, match="cannot write"):
        results.write_dataset("results/blocked/t.nc", _dataset())
    assert [p.name for p in blocker.parent.iterdir()] == ["blocked"]


def test_a_failing_writer_leaves_the_old_file_whole(settings_env):
    results.write_dataset("results/keep.nc", _dataset(20))
    before = files.sha256(files.resolve("results/keep.nc"))

    def boom(tmp):
        tmp.write_bytes(b"half a file")
        raise OSError(28, "No space left on device")

    with pytest.raises(files.WriteRefused, match="No space left"):
        files.atomic_write("results/keep.nc", boom)
    assert files.sha256(files.resolve("results/keep.nc")) == before
    assert [p.name for p in files.resolve("results").iterdir()] == ["keep.nc"]


@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_written_files_follow_the_umask(settings_env, umask, mask):
    """Results are readable as the user's umask allows (a shared data volume, another account)."""
    umask(mask)
    files.atomic_write("results/a.bin", lambda tmp: tmp.write_bytes(b"x"))
    results.write_dataset("results/t.nc", _dataset())
    for name in ("a.bin", "t.nc"):
        assert files.resolve(f"results/{name}").stat().st_mode & 0o777 == 0o666 & ~mask, name


def test_paths_cannot_escape_the_data_directory(settings_env):
    with pytest.raises(files.StorageError):
        files.resolve("../../etc/passwd")
    with pytest.raises(files.StorageError):
        files.specimen_path("../x")

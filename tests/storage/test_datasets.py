"""A study's combined dataset, from finished case files: its layout along the swept parameters,
its provenance, and what the CF checker says of it. The curves are synthetic here; the suite's
end-to-end tests check the same on files from real YADE runs."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from simulations import TRIAXIAL
from simulations.study import StudySpec, expand
from storage import cases as case_store
from storage import datasets, files, results
from storage.db import session_scope
from storage.studies import create_study
from tests.cf import assert_provenance, cf_problems, units_problems

BASE = {"n_particles": 300, "seed": 7}


def _finish_with_file(session, case) -> None:
    """Finish a case as the worker does: its file (synthetic curves) written, then the case done."""
    attempt = case_store.claim_case(session=session, case_id=case.id, worker="w1")
    x = np.linspace(0.0, 0.05 + 0.01 * case.id, 40)
    arrays = {name: np.sin(x * (i + 1)) for i, name in enumerate(TRIAXIAL.outputs)}
    arrays.update({"axial_strain": x, "time": 10 * x, "lateral_strain_x": -x / 3, "lateral_strain_z": -x / 3})
    summary = {"peak_deviatoric_stress": 1e5 * (1 + case.id), "axial_strain_at_peak": 0.01}
    ds = results.build_case_dataset(kind_name="triaxial", arrays=arrays, attrs=summary, params=case.params,
                                    case_hash=case.hash, provenance={"yade_version": "2023.02a"})
    relative = files.case_result_path(case.id, attempt.number)
    checksum = results.write_dataset(relative, ds)
    case_store.finish_case(session=session, case_id=case.id, attempt_id=attempt.id, outcome="done",
                           result_path=relative, checksum=checksum, summary=summary)


def test_a_grid_with_a_word_swept_and_a_point_unfinished_is_cf_clean(settings_env):
    """Two swept parameters, one of them a choice of words (stored as CF characters); the point
    without a result is NaN, its hash empty. Every case's hash and parameters stay along the grid."""
    spec = StudySpec.model_validate({"name": "cf-grid", "kind": "triaxial", "base": BASE,
                                     "sweep": {"grid": {"beta_r": [0.0, 0.2], "rolling_law": ["paper", "yade"]}}})
    with session_scope() as s:
        study = create_study(session=s, spec=spec.model_dump(mode="json"), kind_name="triaxial",
                             swept=spec.swept(), cases=expand(spec), rerun=False, yade_version="2023.02a")
        unfinished = study.cases[-1]
        for case in study.cases[:-1]:
            _finish_with_file(s, case)
        s.flush()
        s.refresh(study)
        hashes = {(c.point["beta_r"], c.point["rolling_law"]): c.hash for c in study.cases[:-1]}
        relative = datasets.study_dataset(session=s, study=study)
        sid, missing = study.id, (unfinished.point["beta_r"], unfinished.point["rolling_law"])
    path = files.resolve(relative)
    # CF wants numbers in a coordinate variable; words stay one, so that ds.sel(rolling_law="yade")
    # works (docs/datasets.md): the one warning kept
    assert cf_problems(path) == ["variable rolling_law: WARN: (5): Possible incorrect declaration of a "
                                 "coordinate variable."]
    with xr.open_dataset(path) as ds:
        assert ds["deviatoric_stress"].dims == ("beta_r", "rolling_law", "axial_strain")
        assert units_problems(ds) == []
        assert ds["beta_r"].attrs["units"] == "1" and "units" not in ds["rolling_law"].attrs
        assert ds["rolling_law"].attrs["long_name"] and ds["lateral_strain_x"].attrs["units"] == "1"
        assert ds["time"].attrs["units"] == "s"
        for (beta_r, law), case_hash in hashes.items():
            point = ds.sel(beta_r=beta_r, rolling_law=law)
            assert point["case_hash"].item() == case_hash
            assert point["yade_version"].item() == "2023.02a"
            assert json.loads(point["case_params"].item())["rolling_law"] == law
        gap = ds.sel(beta_r=missing[0], rolling_law=missing[1])
        assert gap["case_hash"].item() == "" and np.isnan(gap["peak_deviatoric_stress"].item())
        assert_provenance(ds.attrs, TRIAXIAL)
        assert ds.attrs["yade_version"] == "2023.02a" and ds.attrs["study_id"] == sid
        assert f"study {sid}: 3 finished case files" in ds.attrs["history"]
        # what every case shares is a global attribute; what is swept is not
        assert ds.attrs["seed"] == BASE["seed"] and ds.attrs["param_n_particles"] == BASE["n_particles"]
        assert "param_beta_r" not in ds.attrs and "param_rolling_law" not in ds.attrs


def test_cases_of_two_yade_versions_are_told_apart(settings_env):
    """A study finished by workers of two YADE builds says both, and which case ran on which."""
    spec = StudySpec.model_validate({"name": "cf-fleet", "kind": "triaxial", "base": BASE,
                                     "sweep": {"grid": {"beta_r": [0.0, 0.2]}}})
    with session_scope() as s:
        study = create_study(session=s, spec=spec.model_dump(mode="json"), kind_name="triaxial",
                             swept=spec.swept(), cases=expand(spec), rerun=False, yade_version="2023.02a")
        for case in study.cases:
            _finish_with_file(s, case)
        first = study.cases[0]
        with xr.open_dataset(files.resolve(first.result_path)) as ds:
            ds = ds.load()
        ds.attrs["yade_version"] = "2025.1"  # as a worker on another build would have written it
        results.write_dataset(first.result_path, ds)
        first.checksum = files.sha256(files.resolve(first.result_path))
        s.flush()
        relative = datasets.study_dataset(session=s, study=study)
    with xr.open_dataset(files.resolve(relative)) as ds:
        assert ds.attrs["yade_version"] == "2023.02a; 2025.1"
        assert ds["yade_version"].sel(beta_r=0.0).item() == "2025.1"
        assert ds["yade_version"].sel(beta_r=0.2).item() == "2023.02a"


def test_replicates_stack_along_their_seeds(settings_env):
    """Replicates differ by their seed only: it is their dimension, and no global seed is claimed."""
    spec = StudySpec.model_validate({"name": "cf-replicates", "kind": "triaxial", "base": BASE, "replicates": 2})
    with session_scope() as s:
        study = create_study(session=s, spec=spec.model_dump(mode="json"), kind_name="triaxial",
                             swept=spec.swept(), cases=expand(spec), rerun=False, yade_version="2023.02a")
        for case in study.cases:
            _finish_with_file(s, case)
        relative = datasets.study_dataset(session=s, study=study)
    assert cf_problems(files.resolve(relative)) == []
    with xr.open_dataset(files.resolve(relative)) as ds:
        assert ds["deviatoric_stress"].dims == ("seed", "axial_strain")
        assert ds["seed"].values.tolist() == [BASE["seed"], BASE["seed"] + 1]
        assert ds["seed"].attrs == {"long_name": "Random seed of the particle generation", "units": "1"}
        assert "seed" not in ds.attrs and "param_seed" not in ds.attrs
        assert ds.attrs["param_n_particles"] == BASE["n_particles"] and units_problems(ds) == []

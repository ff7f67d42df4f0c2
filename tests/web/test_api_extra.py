"""The dashboard's extra endpoints in-process (web/api_extra.py): the ready study files."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from web import api_extra

SPEC = {"name": "from-json", "kind": "triaxial", "base": {"n_particles": 300},
        "sweep": {"grid": {"beta_r": [0.0, 0.2]}}}


@pytest.fixture
def studies(settings_env, tmp_path, monkeypatch):
    """A studies/ folder of one JSON, one YAML and one unreadable JSON file, served by the app."""
    from api.main import create_app

    folder = tmp_path / "studies"
    folder.mkdir()
    (folder / "a.json").write_text(json.dumps(SPEC))
    (folder / "b.yaml").write_text("name: from-yaml\nkind: impact\n")
    (folder / "broken.json").write_text("{not json")
    monkeypatch.setattr(api_extra, "STUDIES_DIR", folder)
    with TestClient(create_app()) as client:
        yield client


def test_json_and_yaml_study_files_are_listed_and_read(studies):
    r = studies.get("/api/study-files")
    assert r.status_code == 200, r.text
    listed = {f["file"]: f for f in r.json()}
    assert sorted(listed) == ["a.json", "b.yaml"]  # the unreadable file is left out, not a 500
    assert (listed["a.json"]["name"], listed["a.json"]["n_cases"]) == ("from-json", 2)
    assert studies.get("/api/study-files/a.json").json() == SPEC
    assert studies.get("/api/study-files/broken.json").status_code == 422


def test_a_calibration_file_is_served_with_its_csv_target_read_in(settings_env, tmp_path, monkeypatch):
    # the project's own Ticino-like calibration, whose target names a csv file beside it
    from api.main import create_app
    from core.config import ROOT

    monkeypatch.setattr(api_extra, "STUDIES_DIR", ROOT / "studies")
    with TestClient(create_app()) as client:
        listed = {f["file"]: f for f in client.get("/api/study-files").json()}
        spec = client.get("/api/study-files/calibration-ticino-like.yaml").json()
    block = spec["calibrate"]
    assert listed["calibration-ticino-like.yaml"]["n_cases"] == block["trials"] * len(block["target"])
    csv = block["target"][0]["csv"]
    assert set(csv) == {"text", "stress_unit", "strain_unit"} and "axial" in csv["text"].lower()
    # what the form would submit validates as the API takes it
    from simulations.study import StudySpec

    StudySpec.model_validate(spec)


def test_a_calibration_file_whose_csv_is_missing_is_refused_naming_it(studies, tmp_path):
    folder = tmp_path / "studies"
    (folder / "cal.yaml").write_text(
        "name: cal\nkind: triaxial\ncalibrate:\n  free: {beta_r: [0, 1]}\n"
        "  target:\n    - {confining_pressure_kpa: 99, csv: gone.csv, stress_unit: kPa, strain_unit: '%'}\n"
        "  match: {deviatoric_stress: 1}\n  trials: 4\n")
    r = studies.get("/api/study-files/cal.yaml")
    assert r.status_code == 422 and "gone.csv" in r.json()["detail"]
    assert "cal.yaml" not in [f["file"] for f in studies.get("/api/study-files").json()]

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

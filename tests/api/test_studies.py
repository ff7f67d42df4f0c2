"""The REST API in-process (real database on both backends, real Redis, no worker listening)."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

SPEC = {"name": "api-test", "kind": "triaxial", "base": {"n_particles": 300},
        "sweep": {"grid": {"beta_r": [0, 0.2], "confining_pressure_kpa": [99, 200]}}}


def test_submit_expands_the_sweep_and_lists_cases(client, auth):
    r = client.post("/api/studies", json=SPEC, headers=auth)
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["total"] == 4 and body["state"] == "queued"
    case = body["cases"][0]
    for key in ("id", "study_id", "hash", "params", "state", "progress", "specimen", "cache_hit", "attempts",
                "summary"):
        assert key in case
    assert case["params"]["friction_angle_deg"] == 45  # defaults filled
    assert len({c["specimen"] for c in body["cases"]}) == 2  # one per confining pressure
    listed = client.get(f"/api/studies/{body['id']}/cases").json()
    assert listed["total"] == 4
    assert client.get(f"/api/cases/{case['id']}").json()["hash"] == case["hash"]


def test_yaml_body_is_accepted(client, auth):
    text = "name: from-yaml\nkind: triaxial\nbase: {n_particles: 300}\n"
    r = client.post("/api/studies", content=text, headers={**auth, "Content-Type": "application/yaml"})
    assert r.status_code == 201, r.text


def test_writes_need_the_token(client, auth):
    assert client.post("/api/studies", json=SPEC).status_code == 401
    assert client.post("/api/studies", json=SPEC, headers={"Authorization": "Bearer wrong"}).status_code == 401
    sid = client.post("/api/studies", json=SPEC, headers=auth).json()["id"]
    assert client.post(f"/api/studies/{sid}/cancel").status_code == 401
    assert client.post("/api/cases/1/retry").status_code == 401


@pytest.mark.parametrize("body, content_type, where, words", [
    ({**SPEC, "base": {"n_particles": 5}}, None, ["base", "n_particles"], "100 ≤ n_particles ≤ 200000"),
    ({**SPEC, "sweep": {"grid": {"beta_r": [0, 99]}}}, None, ["sweep", "grid", "beta_r", 1], "β_r"),
    ({**SPEC, "base": {"beta_rr": 0.1}}, None, ["base", "beta_rr"], "Extra inputs"),
    ({**SPEC, "kind": "shear-box"}, None, ["kind"], "allowed: impact, triaxial"),
    ({**SPEC, "sweep": {"grid": {"seed": list(range(2000))}}}, None, ["sweep"], "at most 1000"),
    ({**SPEC, "sweep": {"zip": {"beta_r": [0, 1], "seed": [1]}}}, None, ["sweep", "zip"], "equal lengths"),
    ({"kind": "triaxial"}, None, ["name"], "required"),
    ('{"name": "x", "kind": "triaxial", "base": {"beta_r": NaN}}', "application/json", [], "NaN"),
    ("name: [unclosed\n", "application/yaml", [], "not valid YAML"),
    ("{not json", "application/json", [], "not valid JSON"),
    ("[1, 2]", "application/json", [], "an object"),
])
def test_bad_input_gets_422_naming_the_field(client, auth, body, content_type, where, words):
    if content_type:
        r = client.post("/api/studies", content=body, headers={**auth, "Content-Type": content_type})
    else:
        r = client.post("/api/studies", json=body, headers=auth)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(d["loc"] == where for d in detail), detail
    text = json.dumps(detail, ensure_ascii=False)
    assert words in text or words.replace("β_r", "beta_r") in text, detail


def test_out_of_range_message_names_the_range(client, auth):
    r = client.post("/api/studies", json={**SPEC, "sweep": {"grid": {"beta_r": [0, 99]}}}, headers=auth)
    assert r.json()["detail"][0]["allowed"] == "0.0 ≤ beta_r ≤ 10.0"


def test_oversized_body_is_413(client, auth):
    big = {**SPEC, "description": "x" * 2000, "base": {"n_particles": 300}, "padding": "y" * 2_000_000}
    assert client.post("/api/studies", json=big, headers=auth).status_code == 413


def test_cancel_queued_then_retry(client, auth):
    study = client.post("/api/studies", json=SPEC, headers=auth).json()
    r = client.post(f"/api/studies/{study['id']}/cancel", headers=auth)
    assert sorted(r.json()["cancelled"]) == sorted(c["id"] for c in study["cases"])
    again = client.get(f"/api/studies/{study['id']}").json()
    assert again["state"] == "cancelled" and again["counts"] == {"cancelled": 4}
    case_id = study["cases"][0]["id"]
    assert client.post(f"/api/cases/{case_id}/retry", headers=auth).json()["state"] == "queued"
    assert client.post(f"/api/cases/{case_id}/retry", headers=auth).status_code == 409


def test_listing_is_newest_first_and_paginated(client, auth):
    ids = [client.post("/api/studies", json={**SPEC, "name": f"s{i}"}, headers=auth).json()["id"] for i in range(3)]
    page = client.get("/api/studies?limit=2").json()
    assert page["total"] == 3 and [s["id"] for s in page["items"]] == ids[::-1][:2]
    assert [s["id"] for s in client.get("/api/studies?offset=2&limit=2").json()["items"]] == ids[:1]
    assert client.get("/api/studies?name=s1").json()["total"] == 1
    assert client.get("/api/studies?limit=0").status_code == 422


def test_missing_things_are_404_and_unfinished_results_409(client, auth):
    assert client.get("/api/studies/999").status_code == 404
    assert client.get("/api/cases/999").status_code == 404
    study = client.post("/api/studies", json=SPEC, headers=auth).json()
    assert client.get(f"/api/cases/{study['cases'][0]['id']}/result.nc").status_code == 409
    assert client.get(f"/api/studies/{study['id']}/dataset.nc").status_code == 409


def test_health_names_what_is_down(client):
    r = client.get("/api/health")
    body = r.json()
    assert body["database"] == "ok" and body["broker"] == "ok"
    assert r.status_code == (200 if body["workers"] else 503)


def test_openapi_documents_the_contract(client):
    doc = client.get("/openapi.json").json()
    for path in ("/api/health", "/api/studies", "/api/studies/{study_id}", "/api/studies/{study_id}/cases",
                 "/api/cases/{case_id}", "/api/cases/{case_id}/result.nc", "/api/studies/{study_id}/dataset.nc",
                 "/api/studies/{study_id}/cancel", "/api/cases/{case_id}/retry"):
        assert path in doc["paths"], path
    assert "StudySpec" in doc["components"]["schemas"]


def test_security_headers_on_pages(client):
    r = client.get("/")
    assert r.status_code == 200
    assert r.headers["x-content-type-options"] == "nosniff"
    assert "frame-ancestors 'none'" in r.headers["content-security-policy"]


ISSUE_37 = {"name": "x", "kind": "triaxial", "base": {}, "sweep": {"zip": {}}}
PLAIN = {"name": "x", "kind": "triaxial", "base": {"n_particles": 300}}


@pytest.mark.parametrize("path", ["/api/studies", "/api/studies/preview"])
@pytest.mark.parametrize("body, where, words", [
    (ISSUE_37, ["sweep", "zip"], "an empty zip sweeps nothing"),
    ({**PLAIN, "sweep": {"grid": {}}}, ["sweep", "grid"], "an empty grid"),
    ({**PLAIN, "sweep": {"cases": []}}, ["sweep", "cases"], "an empty cases"),
    ({**PLAIN, "base": {"beta_r": True}}, ["base", "beta_r"], "a number is required"),
    ({**PLAIN, "base": {"beta_r": "0.15"}}, ["base", "beta_r"], "0.0 ≤ beta_r ≤ 10.0"),
    ({**PLAIN, "sweep": {"grid": {"beta_r": [0.1, 0.1]}}}, ["sweep", "grid", "beta_r", 1], "repeats"),
    ({**PLAIN, "sweep": {"zip": {"beta_r": [0.1, 0.1]}}}, ["sweep", "zip"], "identical to case 0"),
    ({**PLAIN, "sweep": {"cases": [{"seed": 2}, {"seed": 2.0}]}}, ["sweep", "cases", 1], "identical"),
    ({**PLAIN, "replicates": "3"}, ["replicates"], "an integer is required"),
    ({**PLAIN, "rerun": "yes"}, ["rerun"], "valid boolean"),  # found by make fuzz
    ({**PLAIN, "rerun": 1}, ["rerun"], "valid boolean"),
    # issue 33: 200,000 grains of 0.1 m in a 2 cm box
    ({**PLAIN, "base": {"n_particles": 200_000, "sample_size_m": [0.02, 0.04, 0.02]}}, ["base", "sample_size_m"],
     "holds 1.6e-05 m³; 200000 grains of mean_radius_m 0.1 m"),
])
def test_empty_sweeps_strict_numbers_and_duplicates_are_422(client, auth, path, body, where, words):
    r = client.post(path, json=body, headers=auth)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(d["loc"] == where for d in detail), detail
    assert words in json.dumps(detail, ensure_ascii=False), detail


def test_yaml_numbers_are_numbers(client, auth):
    text = "name: y\nkind: triaxial\nbase: {n_particles: 300, inertial_number: 1e-4, beta_r: 2E-1}\n"
    r = client.post("/api/studies/preview", content=text, headers={"Content-Type": "application/yaml"})
    assert r.status_code == 200, r.text
    r = client.post("/api/studies", content=text, headers={**auth, "Content-Type": "application/yaml"})
    assert r.status_code == 201, r.text
    params = r.json()["cases"][0]["params"]
    assert (params["inertial_number"], params["beta_r"]) == (1e-4, 0.2)


def test_preview_lists_the_first_errors_and_counts_the_rest(client):
    text = "name: many\nkind: triaxial\nbase:\n" + "".join(f"  k{i}: 1\n" for i in range(2000))
    r = client.post("/api/studies/preview", content=text, headers={"Content-Type": "application/yaml"})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert len(detail) == 51 and detail[0]["loc"][0] == "base"
    assert detail[-1]["type"] == "too_many_errors" and "1950 more errors" in detail[-1]["msg"]


def test_preview_is_rate_limited_like_a_submission(monkeypatch, settings_env, auth):
    """Previews need no token: a made-up token per request does not escape the per-address limit."""
    from api.main import create_app
    from core.config import get_settings

    monkeypatch.setenv("GRAINLAB_RATE_LIMIT_PER_MIN", "3")
    get_settings.cache_clear()
    with TestClient(create_app()) as c:
        codes = [c.post("/api/studies/preview", json=SPEC, headers={"Authorization": f"Bearer made-up-{i}"})
                 for i in range(4)]
        assert [r.status_code for r in codes] == [200, 200, 200, 429], codes[-1].text
        assert int(codes[-1].headers["Retry-After"]) >= 1 and "client address" in codes[-1].json()["detail"]
        assert c.post("/api/studies/preview", json=SPEC, headers=auth).status_code == 200  # its own bucket


def test_a_wrong_method_gets_405_naming_every_method_of_the_path(client):
    r = client.options("/api/studies")
    assert r.status_code == 405 and r.headers["allow"] == "GET, POST"
    r = client.get("/api/studies/preview")  # not a study id: the path has POST only
    assert r.status_code == 405 and r.headers["allow"] == "POST"
    assert client.delete("/api/studies/1").headers["allow"] == "GET"


def test_a_repeated_query_parameter_is_refused_by_name(client):
    r = client.get("/api/studies?limit=2&limit=x")  # found by make fuzz: the last value was taken
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "limit"]
    assert client.get("/api/studies?limit=2&offset=0").status_code == 200

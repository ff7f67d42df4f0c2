"""HTTP caching of a study and its case list: the study's version as the ETag, 304 on If-None-Match."""

from __future__ import annotations

from storage import cases as case_store
from storage.db import session_scope

SPEC = {"name": "etag", "kind": "triaxial", "base": {"n_particles": 300}, "sweep": {"grid": {"beta_r": [0, 0.2]}}}


def _progress(case_id: int, progress: float) -> None:
    """What a worker does while a case runs: claim it, then record progress."""
    with session_scope() as s:
        attempt = case_store.claim_case(session=s, case_id=case_id, worker="test")
        case_store.record_progress(session=s, case_id=case_id, attempt_id=attempt.id, progress=progress,
                                   status={"iteration": 1})


def test_a_study_revalidates_with_its_version_as_etag(client, auth):
    created = client.post("/api/studies", json=SPEC, headers=auth).json()
    path = f"/api/studies/{created['id']}"
    first = client.get(path)
    tag = first.headers["etag"]
    assert first.status_code == 200 and tag.startswith('"') and "no-cache" in first.headers["cache-control"]
    assert client.get(path).headers["etag"] == tag  # the same state, the same tag

    same = client.get(path, headers={"If-None-Match": tag})
    assert same.status_code == 304 and same.content == b"" and same.headers["etag"] == tag
    assert client.get(path, headers={"If-None-Match": f'"other", W/{tag}'}).status_code == 304
    assert client.get(path, headers={"If-None-Match": '"other"'}).status_code == 200

    _progress(created["cases"][0]["id"], 0.5)
    moved = client.get(path, headers={"If-None-Match": tag})
    assert moved.status_code == 200 and moved.headers["etag"] != tag
    assert moved.json()["state"] == "running" and moved.json()["progress"] > 0


def test_a_case_list_revalidates_per_page(client, auth):
    created = client.post("/api/studies", json=SPEC, headers=auth).json()
    path = f"/api/studies/{created['id']}/cases"
    tag = client.get(path).headers["etag"]
    assert client.get(path, headers={"If-None-Match": tag}).status_code == 304
    other_page = client.get(f"{path}?limit=1", headers={"If-None-Match": tag})
    assert other_page.status_code == 200 and len(other_page.json()["items"]) == 1  # another page, another tag
    assert client.get(path, headers={"If-None-Match": client.get(f"/api/studies/{created['id']}")
                                     .headers["etag"]}).status_code == 200  # the study's tag is not the list's

    _progress(created["cases"][1]["id"], 0.25)
    moved = client.get(path, headers={"If-None-Match": tag})
    assert moved.status_code == 200 and [c["state"] for c in moved.json()["items"]] == ["queued", "running"]


def test_a_missing_study_is_404_whatever_the_tag(client):
    for path in ("/api/studies/999", "/api/studies/999/cases"):
        r = client.get(path, headers={"If-None-Match": "*"})
        assert r.status_code == 404 and "etag" not in r.headers, path

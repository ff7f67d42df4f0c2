"""The Python client against the live stack (real worker, Redis, YADE), plus its retry and failure logic."""

from __future__ import annotations

import json
import time

import httpx
import pytest
import xarray as xr
import yaml

from client.api import ApiError, Client, ServerError, StudyFailed
from devkit import synthetic
from tests.stack import TOKEN, free_port

from .conftest import FIG2_SPEC, TRIAXIAL_VARIABLES, small_spec


def test_round_trip_returns_labelled_xarray(gl, done_study):
    assert done_study["state"] == "done" and done_study["total"] == 2
    assert done_study["swept"] == ["beta_r"]
    ds = gl.dataset(done_study["id"])
    assert isinstance(ds, xr.Dataset)
    for name in TRIAXIAL_VARIABLES:
        assert name in ds, name
        assert "beta_r" in ds[name].dims and "axial_strain" in ds[name].dims
        assert ds[name].attrs.get("units") and ds[name].attrs.get("long_name")
    assert ds["deviatoric_stress"].attrs["units"] == "Pa"
    assert sorted(ds["beta_r"].values.tolist()) == [0.0, 0.2]
    curve = ds["deviatoric_stress"].sel(beta_r=0.2)
    assert curve.dims == ("axial_strain",) and float(curve.max()) > 0
    assert ds["peak_deviatoric_stress"].sel(beta_r=0.0) > 0

    cases = gl.cases(done_study["id"])
    assert len(cases) == 2 and {c["state"] for c in cases} == {"done"}
    assert {c["point"]["beta_r"] for c in cases} == {0.0, 0.2}
    assert all(c["params"]["n_particles"] == 300 for c in cases)
    assert len({c["specimen"] for c in cases}) == 1  # β_r is not a specimen parameter

    one = gl.case_dataset(cases[0]["id"])
    assert "step" in one.dims and "axial_strain" in one
    assert all(name in one for name in TRIAXIAL_VARIABLES)
    assert "peak_deviatoric_stress" in one.attrs
    assert gl.case(cases[0]["id"])["attempts"]


def test_listing_and_study(gl, done_study):
    listed = gl.studies(limit=10)
    assert done_study["id"] in [s["id"] for s in listed]
    assert gl.study(done_study["id"])["progress"] == pytest.approx(1.0)


def test_polling_a_study_revalidates_it_with_its_etag(gl, done_study):
    # a fresh client: its first read is a 200 with the study's ETag, the next an empty 304
    with Client(gl.url, gl.token) as fresh:
        statuses = []
        fresh._http.event_hooks["response"].append(lambda r: statuses.append(r.status_code))
        first, again = fresh.study(done_study["id"]), fresh.study(done_study["id"])
    assert statuses == [200, 304]
    assert again == first and again is not first and again["state"] == "done"


@pytest.mark.parametrize("suffix", ["yaml", "json"])
def test_submit_file_reuses_finished_cases(gl, done_study, tmp_path, suffix):
    path = tmp_path / f"study.{suffix}"
    spec = {**FIG2_SPEC, "name": f"from-{suffix}-file"}
    path.write_text(yaml.safe_dump(spec) if suffix == "yaml" else json.dumps(spec))
    study = gl.submit(path)
    assert study["name"] == f"from-{suffix}-file" and len(study["cases"]) == 2
    assert all(c["cache_hit"] for c in study["cases"])
    assert gl.wait(study["id"], progress=True, interval=0.2, timeout=60)["state"] == "done"


def test_downloads_follow_the_umask(stack, tmp_path, umask):
    """A fetched file is the user's like any other they create (0644 under umask 022), not 0600."""
    _, (case_id,) = synthetic.seed_into(stack.env, "client-umask", {"beta_r": [0.11]})
    with Client(stack.url, TOKEN) as gl:
        for mask in (0o022, 0o027):
            umask(mask)
            path = gl.download_case(case_id, tmp_path / f"case-{mask:o}.nc")
            assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_4xx_raises_api_error_with_field_detail(gl):
    bad = {**FIG2_SPEC, "base": {**FIG2_SPEC["base"], "friction_angle_deg": 95}}
    with pytest.raises(ApiError) as info:
        gl.submit(bad)
    err = info.value
    assert err.status == 422
    assert isinstance(err.detail, list) and err.detail
    item = next(e for e in err.detail if e["loc"] == ["base", "friction_angle_deg"])
    assert "friction_angle_deg" in item["allowed"] and "89" in item["allowed"]
    assert "base.friction_angle_deg" in str(err)

    with pytest.raises(ApiError) as info:
        gl.study(987654)
    assert info.value.status == 404 and isinstance(info.value.detail, str)


def test_write_without_token_is_refused(stack):
    with Client(stack.url, token="", retries=0) as anonymous:
        with pytest.raises(ApiError) as info:
            anonymous.submit(FIG2_SPEC)
    assert info.value.status == 401


def test_address_from_the_environment(monkeypatch):
    """GRAINLAB_URL when set; otherwise GRAINLAB_PORT on 127.0.0.1 (a stack from `GRAINLAB_PORT=N make up`)."""
    monkeypatch.delenv("GRAINLAB_URL", raising=False)
    monkeypatch.delenv("GRAINLAB_PORT", raising=False)
    with Client() as gl:
        assert gl.url == "http://127.0.0.1:8000"
    monkeypatch.setenv("GRAINLAB_PORT", "18901")
    with Client() as gl:
        assert gl.url == "http://127.0.0.1:18901"
    monkeypatch.setenv("GRAINLAB_URL", "http://example.invalid:9000/")
    with Client() as gl:
        assert gl.url == "http://example.invalid:9000"


def test_connection_errors_are_retried_with_bounded_backoff():
    with Client(f"http://127.0.0.1:{free_port()}", TOKEN, retries=3, backoff=0.02, backoff_max=0.05) as dead:
        t0 = time.monotonic()
        with pytest.raises(ServerError) as info:
            dead.studies()
    assert info.value.status is None and info.value.attempts == 4
    assert time.monotonic() - t0 < 5


def _mock(handler) -> Client:
    return Client("http://grainlab.test", TOKEN, retries=3, backoff=0.01, backoff_max=0.02,
                  transport=httpx.MockTransport(handler))


def test_5xx_is_retried_then_succeeds():
    calls = []

    def handler(request: httpx.Request) -> httpx.Response:
        calls.append(request.url.path)
        if len(calls) < 3:
            return httpx.Response(503, json={"detail": "starting"})
        return httpx.Response(200, json={"id": 1, "state": "queued"})

    with _mock(handler) as client:
        assert client.study(1)["state"] == "queued"
    assert calls == ["/api/studies/1"] * 3


def test_submission_is_not_repeated_after_a_500():
    calls = []

    def handler(request: httpx.Request) -> httpx.Response:
        calls.append(request.method)
        return httpx.Response(500, text="boom")

    with _mock(handler) as client, pytest.raises(ServerError) as info:
        client.submit(FIG2_SPEC)
    assert info.value.status == 500 and calls == ["POST"]


def test_wait_raises_with_the_failed_cases_reasons():
    study = {"id": 5, "name": "s", "state": "failed", "progress": 1.0, "total": 2,
             "counts": {"done": 1, "failed": 1}}
    cases = [{"id": 9, "state": "done", "point": {"beta_r": 0.0}, "reason": None, "attempts": []},
             {"id": 10, "state": "failed", "point": {"beta_r": 0.2}, "reason": "YADE exited with code 1",
              "attempts": [{"number": 1, "reason": "YADE exited with code 1"}]}]

    def handler(request: httpx.Request) -> httpx.Response:
        if request.url.path == "/api/studies/5":
            return httpx.Response(200, json=study)
        return httpx.Response(200, json={"total": 2, "offset": 0, "limit": 1000, "items": cases})

    with _mock(handler) as client, pytest.raises(StudyFailed) as info:
        client.wait(5, progress=False)
    assert info.value.state == "failed"
    assert info.value.failures == [{"case_id": 10, "state": "failed", "point": {"beta_r": 0.2},
                                    "reason": "YADE exited with code 1"}]
    assert "YADE exited with code 1" in str(info.value) and "beta_r=0.2" in str(info.value)


def test_cancel_then_retry(gl):
    study = gl.submit(small_spec("client-cancel-retry", seed=101))
    case_id = study["cases"][0]["id"]
    assert case_id in gl.cancel(study["id"])
    with pytest.raises(StudyFailed) as info:
        gl.wait(study["id"], progress=False, interval=0.3, timeout=60)
    assert info.value.state == "cancelled"
    assert info.value.failures[0]["case_id"] == case_id

    again = gl.retry(case_id)
    assert again["id"] == case_id and again["state"] in ("queued", "preparing", "running")
    with pytest.raises(ApiError) as info:  # only failed or cancelled cases can be retried
        gl.retry(case_id)
    assert info.value.status == 409
    gl.cancel(study["id"])  # free the worker for the other tests

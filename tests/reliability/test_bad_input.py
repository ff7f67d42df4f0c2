"""Bad input against the live API: Schemathesis over /openapi.json (every check, stateful links; fuzz.py),
then the classes of bad study files a user or a script sends, each refused with a 4xx naming the problem.
(tests/api/test_studies.py covers the basic cases in-process; these go further, over real HTTP.)"""

from __future__ import annotations

import json
import time

import httpx
import pytest

from tests.stack import TOKEN, Stack

from . import fuzz
from .common import raw_http, record

STUDY_BODIES = ("--include-name", "POST /api/studies", "--include-name", "POST /api/studies/preview")


@pytest.fixture(scope="module")
def api(tmp_path_factory, redis_url):
    """The API alone (no worker: generated valid studies are stored and queued, never run)."""
    s = Stack(data_dir=tmp_path_factory.mktemp("badinput"), extra_env={"GRAINLAB_RATE_LIMIT_PER_MIN": "0"})
    s.start_api_alone()
    yield s
    s.stop_all()
    from tests.conftest import _drop_queue

    _drop_queue(s.queue)


def test_schemathesis_every_check_fuzzing_and_stateful_links(api):
    """Every stock check (fuzz_hooks.py for the study bodies), a fixed seed, bounded examples: the
    study bodies fuzzed harder (the typed schema brings them to sweep expansion), then every
    operation with the stateful links (a created study, read, cancelled, its cases retried)."""
    t0 = time.monotonic()
    # This stack has no worker on its queue, so its health answers 503 (documented) by design:
    health = httpx.get(f"{api.url}/api/health", timeout=10)
    assert health.status_code == 503 and health.json()["workers"] == [], health.text
    # one Schemathesis worker: with two, the same seed sometimes ended with 87-111 test cases instead of 202
    bodies = fuzz.run(api.url, TOKEN, examples=100, seed=20261212, phases="examples,fuzzing", cwd=api.data_dir,
                      timeout=150, extra=STUDY_BODIES, workers=1)
    assert bodies.returncode == 0, bodies.output[-6000:]
    every = fuzz.run(api.url, TOKEN, examples=10, seed=20261212, cwd=api.data_dir, timeout=150)
    assert every.returncode == 0, every.output[-6000:]
    assert "Stateful" in every.output and every.failures == [], every.output[-3000:]
    log = (api.data_dir / "api.log").read_text()
    assert " 500 " not in log and "Traceback" not in log, log[-4000:]
    total = bodies.requests + every.requests
    record("bad input", "Schemathesis: every check, fuzzing + stateful links over /openapi.json",
           requests=total, study_bodies=bodies.requests, every_operation=every.requests, server_errors=0,
           schema_mismatches=0, seconds=round(time.monotonic() - t0, 1))
    assert bodies.requests >= 100 and every.requests >= 200, (bodies.requests, every.requests)


SPEC = {"name": "bad-input", "kind": "triaxial", "base": {"n_particles": 300}}
LAUGHS = ("a0: &a0 [1,1,1,1,1,1,1,1,1,1]\n"
          + "".join(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 10) + "]\n" for i in range(1, 9))
          + "name: laughs\nkind: triaxial\n")

# (class, body, content type, words the answer must contain)
BAD = [
    ("malformed YAML", "name: x\n  kind: triaxial\n base: [\n", "application/yaml", "not valid YAML"),
    ("malformed YAML", "name: x\nkind: triaxial\nbase: {n_particles: 300\n", "application/yaml", "not valid YAML"),
    ("malformed YAML", "\tname: x\n", "application/yaml", "not valid YAML"),
    ("malformed YAML", "? [a, b]\n: 1\nname: x\n", "application/yaml", "not valid YAML"),
    ("malformed YAML", "- just\n- a list\n", "application/yaml", "is an object"),
    ("malformed YAML", LAUGHS, "application/yaml", "more than 200000 values"),
    ("malformed YAML", "[" * 50000 + "]" * 50000, "application/yaml", "nesting depth"),
    ("malformed YAML", b"name: \xff\xfe\n", "application/yaml", "not valid YAML"),
    ("malformed JSON", "[" * 50000 + "]" * 50000, "application/json", "nested too deeply"),
    ("malformed JSON", '{"name": "x", "kind": "triaxial", "base": {"n_particles": 1' + "0" * 5000 + "}}",
     "application/json", "not valid JSON"),
    ("malformed JSON", "", "application/json", "not valid JSON"),
    ("NaN / infinite", '{"name": "x", "kind": "triaxial", "base": {"beta_r": Infinity}}', "application/json",
     "not a number a study may contain"),
    ("NaN / infinite", '{"name": "x", "kind": "triaxial", "base": {"beta_r": -Infinity}}', "application/json",
     "not a number"),
    ("NaN / infinite", '{"name": "x", "kind": "triaxial", "base": {"beta_r": 1e999}}', "application/json",
     "NaN and infinite"),
    ("NaN / infinite", "name: x\nkind: triaxial\nbase: {beta_r: .nan}\n", "application/yaml", "NaN and infinite"),
    ("NaN / infinite", "name: x\nkind: triaxial\nsweep: {grid: {beta_r: [0.1, -.inf]}}\n", "application/yaml",
     "NaN and infinite"),
    ("NaN / infinite", '{"name": "x", "kind": "triaxial", "sweep": {"cases": [{"damping": NaN}]}}',
     "application/json", "not a number"),
]
# (class, JSON body, expected location, words)
BAD_JSON = [
    ("particle counts", {**SPEC, "base": {"n_particles": -300}}, ["base", "n_particles"], "100 ≤ n_particles"),
    ("particle counts", {**SPEC, "base": {"n_particles": 0}}, ["base", "n_particles"], "100 ≤ n_particles"),
    ("particle counts", {**SPEC, "base": {"n_particles": 10**12}}, ["base", "n_particles"], "≤ 200000"),
    ("particle counts", {**SPEC, "base": {"n_particles": 300.5}}, ["base", "n_particles"], "integer"),
    ("particle counts", {**SPEC, "base": {"n_particles": "lots"}}, ["base", "n_particles"], "integer"),
    ("particle counts", {**SPEC, "base": {"n_particles": [300]}}, ["base", "n_particles"], "integer"),
    ("particle counts", {**SPEC, "sweep": {"grid": {"n_particles": [300, -1]}}}, ["sweep", "grid", "n_particles", 1],
     "100 ≤ n_particles"),
    ("unknown parameters", {**SPEC, "base": {"n_particle": 300}}, ["base", "n_particle"], "Extra inputs"),
    ("unknown parameters", {**SPEC, "sweep": {"grid": {"friction": [30, 40]}}}, ["sweep", "grid", "friction"],
     "Extra inputs"),
    ("unknown parameters", {**SPEC, "sweep": {"zip": {"bogus": [1]}}}, ["sweep", "zip", "bogus"], "Extra inputs"),
    ("unknown parameters", {**SPEC, "sweep": {"cases": [{"beta_r": 0.1}, {"betar": 0.2}]}},
     ["sweep", "cases", 1, "betar"], "Extra inputs"),
    ("unknown parameters", {**SPEC, "parameters": {"beta_r": 1}}, ["parameters"], "Extra inputs"),
    ("unknown parameters", {**SPEC, "sweep": {"grid": {"beta_r": [0.1]}, "mode": "grid"}}, ["sweep", "mode"],
     "Extra inputs"),
    ("wrong kinds", {**SPEC, "kind": "Triaxial"}, ["kind"], "unknown kind"),
    ("wrong kinds", {**SPEC, "kind": "shear-box; rm -rf /"}, ["kind"], "unknown kind"),
    ("wrong kinds", {**SPEC, "kind": None}, ["kind"], "valid string"),
    ("wrong kinds", {**SPEC, "kind": ["triaxial"]}, ["kind"], "valid string"),
    ("wrong kinds", {"name": "x", "base": {}}, ["kind"], "required"),
    ("wrong kinds", {**SPEC, "kind": "impact", "base": {"confining_pressure_kpa": 99, "n_particles": 300}},
     ["base", "confining_pressure_kpa"], "Extra inputs"),
    ("enormous sweeps", {**SPEC, "sweep": {"grid": {"seed": list(range(40)), "beta_r": [0.1 * i for i in range(40)]}}},
     ["sweep"], "expands to 1600 cases; at most 1000"),
    ("enormous sweeps", {**SPEC, "sweep": {"grid": {f"p{i}": list(range(100)) for i in range(10)}}},
     ["sweep"], "expands to 100000000000000000000 cases"),
    ("enormous sweeps", {**SPEC, "replicates": 100, "sweep": {"grid": {"beta_r": [0.1 * i for i in range(11)]}}},
     ["sweep"], "1100 cases"),
    ("enormous sweeps", {**SPEC, "replicates": 10**6}, ["replicates"], "≤ 100"),
    ("enormous sweeps", {**SPEC, "sweep": {"cases": [{"seed": i} for i in range(5000)]}}, ["sweep"],
     "5000 cases"),
    ("enormous sweeps", {**SPEC, "sweep": {"zip": {"seed": list(range(20000))}}}, ["sweep"], "20000 cases"),
]


def _post(api: Stack, body, content_type: str | None = None) -> httpx.Response:
    with api.client() as c:
        if content_type is None:
            return c.post("/api/studies", json=body)
        return c.post("/api/studies", content=body.encode() if isinstance(body, str) else body,
                      headers={"Content-Type": content_type})


def _total_studies(api: Stack) -> int:
    with api.client() as c:
        return c.get("/api/studies?limit=1").json()["total"]


@pytest.mark.parametrize("klass, body, content_type, words", BAD, ids=[f"{b[0]}-{i}" for i, b in enumerate(BAD)])
def test_unreadable_bodies_get_a_422_that_says_why(api, klass, body, content_type, words):
    before = _total_studies(api)
    t0 = time.monotonic()
    r = _post(api, body, content_type)
    elapsed = time.monotonic() - t0
    assert r.status_code == 422, r.text[:500]
    assert words in json.dumps(r.json(), ensure_ascii=False), r.text[:500]
    assert elapsed < 5, f"{klass} took {elapsed:.1f} s to refuse"
    assert _total_studies(api) == before  # nothing stored
    record("bad input", klass, requests=1, refused=1, stored=0)


@pytest.mark.parametrize("klass, body, where, words", BAD_JSON, ids=[f"{b[0]}-{i}" for i, b in enumerate(BAD_JSON)])
def test_bad_studies_get_a_422_naming_the_field(api, klass, body, where, words):
    before = _total_studies(api)
    r = _post(api, body)
    assert r.status_code == 422, r.text[:500]
    detail = r.json()["detail"]
    assert any(d["loc"][:len(where)] == where for d in detail), detail[:5]
    assert words in json.dumps(detail, ensure_ascii=False), detail[:5]
    assert _total_studies(api) == before
    record("bad input", klass, requests=1, refused=1, stored=0)


def test_oversized_bodies_are_refused_before_they_are_read(api):
    big = json.dumps({**SPEC, "description": "x" * 1_500_000})
    with api.client() as c:
        r = c.post("/api/studies", content=big, headers={"Content-Type": "application/json"})
        assert r.status_code == 413 and "at most" in r.json()["detail"]
        r = c.post("/api/studies/preview", content=big, headers={"Content-Type": "application/yaml"})
        assert r.status_code == 413
    # a declared length that is not a number: refused by the HTTP server or the API, never a 5xx
    status, _ = raw_http(api, b"POST /api/studies/preview HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                              b"Content-Length: 12abc\r\n\r\n{}")
    assert 400 <= status < 500, status
    record("bad input", "oversized bodies", requests=3, refused=3, stored=0)


def _base36(n: int) -> str:
    digits = "0123456789abcdefghijklmnopqrstuvwxyz"
    out = ""
    while True:
        n, r = divmod(n, 36)
        out = digits[r] + out
        if not n:
            return out


def _meanwhile(api: Stack, path: str, body: str, content_type: str) -> tuple[httpx.Response, bool]:
    """POST ``body`` and, while it is handled, GET the study list: (the POST's answer, whether the
    GET was answered before it)."""
    import threading

    done: dict = {}

    def post():
        with api.client() as c:
            done["response"] = c.post(path, content=body, headers={"Content-Type": content_type}, timeout=60)
        done["at"] = time.monotonic()

    thread = threading.Thread(target=post)
    thread.start()
    time.sleep(0.3)  # the body is being handled
    with api.client() as c:
        assert c.get("/api/studies?limit=1").status_code == 200
    answered = time.monotonic()
    thread.join(60)
    return done["response"], answered < done["at"]


def test_a_large_preview_is_parsed_off_the_event_loop_and_its_errors_capped(api):
    """90,000 unknown keys: 50 errors and a count come back, and a GET meanwhile is not kept waiting."""
    body = "name: big\nkind: triaxial\nbase:\n" + "".join(f" x{_base36(i)}: 1\n" for i in range(90_000))  # 0.9 MB
    r, get_first = _meanwhile(api, "/api/studies/preview", body, "application/yaml")
    detail = r.json()["detail"]
    assert r.status_code == 422 and len(detail) == 51, r.status_code
    assert detail[-1]["msg"].startswith("89950 more errors")
    assert get_first, "the GET waited for the preview: it is parsed on the event loop"
    record("bad input", "90,000 unknown keys in a preview", requests=2, refused=1, stored=0)


def test_a_large_submission_is_stored_off_the_event_loop(api):
    body = json.dumps({**SPEC, "name": "many", "sweep": {"grid": {"seed": list(range(1000))}}})
    r, get_first = _meanwhile(api, "/api/studies", body, "application/json")
    assert r.status_code == 201 and r.json()["total"] == 1000, r.text[:300]
    assert get_first, "the GET waited for the submission: it is stored on the event loop"

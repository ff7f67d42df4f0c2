"""Security against the live stack: tokens, read tokens, no user string in a shell/path/eval, safe YAML,
body limits (chunked too), per-token rate limit, security headers, no cross-site writes, downloads confined
to the data directory, and YADE's own network servers out of reach."""

from __future__ import annotations

import ast
import inspect
import json
import re
import sqlite3
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from devkit import synthetic
from tests.stack import ROOT, TOKEN, Stack

from .common import TINY, cases_of, listening_ports, raw_http, record, running_case, submit, wait_for

SPEC = {"name": "sec", "kind": "triaxial", "base": {**TINY}}


def _api_only(data_dir: Path, **env: str) -> Stack:
    return Stack(data_dir=data_dir, extra_env=env).start_api_alone()


@pytest.fixture(scope="module")
def live(tmp_path_factory, redis_url):
    """A full stack (worker + API) for the tests that run YADE."""
    s = Stack(data_dir=tmp_path_factory.mktemp("security")).start()
    yield s
    s.stop_all()


@pytest.fixture(scope="module")
def guarded(tmp_path_factory, redis_url):
    """The API alone, with a read token and a small submission rate (30 a minute)."""
    s = _api_only(tmp_path_factory.mktemp("guarded"), GRAINLAB_READ_TOKEN="reader-token",
                  GRAINLAB_RATE_LIMIT_PER_MIN="30")
    yield s
    s.stop_all()
    from tests.conftest import _drop_queue

    _drop_queue(s.queue)


def _writes(stack: Stack) -> list[tuple[str, str]]:
    doc = httpx.get(f"{stack.url}/openapi.json", timeout=10).json()
    return [(m.upper(), p) for p, ops in doc["paths"].items() for m in ops if m in ("post", "put", "patch", "delete")]


def _fill(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "1", path)


def test_every_write_needs_the_write_token(guarded):
    writes = _writes(guarded)
    assert ("POST", "/api/studies") in writes and len(writes) >= 4
    tried = 0
    for method, path in writes:
        for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": f"Bearer {TOKEN}x"},
                        {"Authorization": f"Bearer {TOKEN[:-1]}"}, {"Authorization": "Bearer reader-token"},
                        {"Authorization": f"Basic {TOKEN}"}, {"Cookie": f"token={TOKEN}"}):
            r = httpx.request(method, f"{guarded.url}{_fill(path)}", headers=headers, json=SPEC, timeout=10)
            if path == "/api/studies/preview":  # validates only, stores nothing: a read
                assert r.status_code in (401, 200, 422), (method, path, headers, r.status_code)
                continue
            assert r.status_code == 401, (method, path, headers, r.status_code, r.text)
            assert r.headers.get("www-authenticate") == "Bearer"
            tried += 1
    record("security", "writes without the write token (every write operation)", requests=tried, let_in=0)


def test_tokens_are_compared_in_constant_time():
    from api import deps

    source = inspect.getsource(deps._matches)
    assert "hmac.compare_digest" in source
    tree = ast.parse(inspect.getsource(deps))
    compares = [n for n in ast.walk(tree) if isinstance(n, ast.Compare)
                and any("token" in ast.unparse(side) for side in (n.left, *n.comparators))]
    assert not compares, [ast.unparse(c) for c in compares]  # no `token == expected` anywhere


def test_a_read_token_can_be_required(guarded):
    paths = ["/api/studies", "/api/studies/1", "/api/studies/1/cases", "/api/cases/1", "/api/cases/1/result.nc",
             "/api/studies/1/dataset.nc", "/api/cases/1/log"]
    for path in paths:
        assert httpx.get(f"{guarded.url}{path}").status_code == 401, path
        assert httpx.get(f"{guarded.url}{path}", headers={"Authorization": "Bearer nope"}).status_code == 401
    ok = {"Authorization": "Bearer reader-token"}
    assert httpx.get(f"{guarded.url}/api/studies", headers=ok).status_code == 200
    assert httpx.get(f"{guarded.url}/api/studies?token=reader-token").status_code == 400  # headers only
    assert httpx.get(f"{guarded.url}/api/studies", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200
    assert httpx.get(f"{guarded.url}/api/health").status_code in (200, 503)  # health stays open for probes
    record("security", "reads without the read token (when one is set)", requests=len(paths) * 2, let_in=0)


def test_submissions_are_rate_limited_per_token(guarded):
    headers = {"Authorization": f"Bearer {TOKEN}"}
    # unauthenticated requests are refused before the window: they cannot fill it
    for _ in range(40):
        assert httpx.post(f"{guarded.url}/api/studies", json=SPEC).status_code == 401
    codes = []
    with httpx.Client(base_url=guarded.url, headers=headers, timeout=30) as c:
        started = time.time()
        for i in range(35):
            r = c.post("/api/studies", json={**SPEC, "name": f"burst {i}"})
            codes.append(r.status_code)
            if r.status_code == 429:
                limited = r
        assert codes.count(201) == 30 and codes[30:] == [429] * 5, codes
        # a minute's window: free again when the first of the burst leaves it
        wait = int(limited.headers["retry-after"])
        assert 60 - (time.time() - started) - 1 <= wait <= 60 and "at most 30 a minute" in limited.json()["detail"]
        # reads are not limited
        assert all(c.get("/api/studies?limit=1").status_code == 200 for _ in range(20))
    record("security", "submission flood (35 in a burst, limit 30/min)", requests=35, let_in=30, limited=5)


def test_yaml_is_loaded_safely(live, tmp_path):
    marker = tmp_path / "pwned"
    bodies = [f"!!python/object/apply:os.system ['touch {marker}']\n",
              f"name: x\nkind: triaxial\nbase: !!python/object/apply:os.system ['touch {marker}']\n",
              "name: !!python/name:os.system x\nkind: triaxial\n",
              f"name: x\nkind: triaxial\ndescription: !!python/object/new:subprocess.Popen [['touch', '{marker}']]\n"]
    for body in bodies:
        with live.client() as c:
            r = c.post("/api/studies", content=body, headers={"Content-Type": "application/yaml"})
        assert r.status_code == 422, r.text
        assert "python/" in json.dumps(r.json()), r.text
    assert not marker.exists()
    from api import submission

    assert "yaml.load(" not in inspect.getsource(submission).replace("yaml.load(text, Loader=SAFE_LOADER)", "")
    import yaml

    # a safe loader (the study files' one adds YAML 1.2 numbers): no Python-object constructors
    assert issubclass(submission.SAFE_LOADER, yaml.constructor.SafeConstructor)
    assert not issubclass(submission.SAFE_LOADER, yaml.constructor.FullConstructor)
    record("security", "YAML with Python tags", requests=len(bodies), let_in=0)


def test_no_user_string_reaches_a_shell_a_path_or_eval(live, tmp_path):
    """Shell metacharacters, path pieces and code in every free-text field: the study runs, nothing happens."""
    marker = tmp_path / "pwned"
    nasty = f"$(touch {marker}) `touch {marker}`; touch {marker} | touch {marker} && ../../../tmp/x " \
            f"__import__('os').system('touch {marker}') {{{{7*7}}}} %s %n ' \" \\ \n\t"
    study = submit(live, name="x (a) + b: c, d. -e", description=nasty)
    assert live.wait_study(study["id"], timeout=180)["state"] == "done"
    for name in (f"a;touch {marker}", "a$(id)", "../etc", "a/b", "a`id`", "a|b", "a\nb"):
        with live.client() as c:
            assert c.post("/api/studies", json={**SPEC, "name": name}).status_code == 422, name
    assert not marker.exists()
    # files are named by ids and hashes only: no user string became part of a path
    for path in live.data_dir.rglob("*"):
        rel = str(path.relative_to(live.data_dir))
        assert re.fullmatch(r"[\w./-]+", rel), rel
        assert "touch" not in rel and "(" not in rel
    # the child's inputs are a data file; its argv holds paths made by grainlab alone
    from simulations import get_kind
    from simulations.runner import command

    argv = command(kind=get_kind("triaxial"), job_path=Path("/data/work/case-00000001-001/job.json"))
    assert argv[-6:-2] == ["-n", "-j", "1", "-x"] and all(" " not in a for a in argv)
    for module in ("workers/child.py", "workers/execute.py", "simulations/runner.py"):
        assert "shell=True" not in (ROOT / module).read_text()
    record("security", "shell/path/code injection through study fields", requests=8, let_in=0)


# the one exec of the service: the code of YADE's launcher and of the case's script, both files of the installation
EXEC_OF_INSTALLED_FILES = {"simulations/scripts/quiet_launch.py"}


def test_no_eval_exec_or_shell_anywhere_in_the_service():
    pattern = re.compile(r"\b(eval|exec)\(|shell=True|os\.system\(|os\.popen\(|pickle\.loads?\(|yaml\.load\((?!text, Loader=SAFE_LOADER)")
    offenders = []
    for folder in ("api", "workers", "storage", "simulations", "core", "client", "web"):
        for path in (ROOT / folder).rglob("*.py"):
            if str(path.relative_to(ROOT)) in EXEC_OF_INSTALLED_FILES:
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if pattern.search(line) and not line.lstrip().startswith("#"):
                    offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not offenders, offenders


def test_chunked_bodies_without_a_length_are_capped(live):
    """A body sent chunked (no Content-Length) is counted as it arrives and refused past the limit."""
    head = (b"POST /api/studies HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer " + TOKEN.encode() +
            b"\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n")
    chunk = b"x" * 65536
    chunks = [b"%x\r\n" % len(chunk) + chunk + b"\r\n" for _ in range(200)]  # 13 MB, far over the 1 MB limit
    t0 = time.monotonic()
    status, answer = raw_http(live, head, chunks + [b"0\r\n\r\n"])
    assert status == 413, answer[:300]
    assert b"at most" in answer and b"x-content-type-options" in answer.lower()
    assert time.monotonic() - t0 < 15
    # a chunked body under the limit is read normally
    body = json.dumps({**SPEC, "name": "chunked"}).encode()
    status, answer = raw_http(live, head, [b"%x\r\n" % len(body) + body + b"\r\n", b"0\r\n\r\n"])
    assert status == 201, answer[:500]
    with live.client() as c:  # the API is still serving
        assert c.get("/api/studies?limit=1").status_code == 200
    record("security", "oversized bodies (declared and chunked)", requests=2, let_in=0)


def test_security_headers_on_every_kind_of_answer(live):
    from api.middleware import HEADERS

    study = submit(live, name="headers")
    live.wait_study(study["id"], timeout=180)
    case_id = study["cases"][0]["id"]
    answers = {
        "dashboard": httpx.get(f"{live.url}/"),
        "json": httpx.get(f"{live.url}/api/studies"),
        "404": httpx.get(f"{live.url}/api/studies/999999"),
        "422": httpx.get(f"{live.url}/api/studies?limit=0"),
        "401": httpx.post(f"{live.url}/api/studies", json=SPEC),
        "413": httpx.post(f"{live.url}/api/studies", content=b"x" * 1_100_000),
        "403": httpx.post(f"{live.url}/api/studies", json=SPEC, headers={"Origin": "https://evil.example"}),
        "netcdf": httpx.get(f"{live.url}/api/cases/{case_id}/result.nc"),
        "openapi": httpx.get(f"{live.url}/openapi.json"),
    }
    for what, r in answers.items():
        for key, value in HEADERS.items():
            assert r.headers.get(key) == value, (what, r.status_code, key, r.headers.get(key))
    assert answers["netcdf"].status_code == 200
    assert "frame-ancestors 'none'" in answers["dashboard"].headers["content-security-policy"]


def test_no_cross_site_writes(live):
    auth = {"Authorization": f"Bearer {TOKEN}"}
    for origin in ("https://evil.example", "http://127.0.0.1.evil.example", "null", f"http://localhost:{live.port}"):
        r = httpx.post(f"{live.url}/api/studies", json=SPEC, headers={**auth, "Origin": origin})
        assert r.status_code == 403 and "cross-site" in r.json()["detail"], (origin, r.status_code)
    # the dashboard's own origin may write (with the token), and so may clients that send no Origin
    r = httpx.post(f"{live.url}/api/studies/preview", json=SPEC, headers={**auth, "Origin": live.url})
    assert r.status_code == 200, r.text
    # no CORS: a foreign page cannot read answers nor preflight a write
    pre = httpx.options(f"{live.url}/api/studies", headers={"Origin": "https://evil.example",
                                                            "Access-Control-Request-Method": "POST",
                                                            "Access-Control-Request-Headers": "authorization"})
    assert "access-control-allow-origin" not in pre.headers
    got = httpx.get(f"{live.url}/api/studies", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in got.headers
    # a cookie is never a credential (so a forged form post carries none)
    r = httpx.post(f"{live.url}/api/studies", data={"name": "x"}, headers={"Cookie": f"token={TOKEN}"})
    assert r.status_code == 401
    record("security", "cross-site writes (foreign Origin, cookies, CORS preflight)", requests=7, let_in=0)


def test_downloads_cannot_escape_the_data_directory(live, tmp_path):
    from core.config import get_settings
    from storage import files

    study = submit(live, name="escape")
    assert live.wait_study(study["id"], timeout=180)["state"] == "done"
    case = cases_of(live, study["id"])[0]
    # through the URL: ids are integers, so no path can be spelled
    for path in ("/api/cases/..%2F..%2Fetc%2Fpasswd/result.nc", "/api/cases/1%2F..%2F..%2Fetc/result.nc",
                 "/api/studies/..%2F..%2F/dataset.nc", "/api/cases/%2Fetc%2Fpasswd/log",
                 "/api/study-files/..%2F..%2Fetc%2Fpasswd", "/api/study-files/%2Fetc%2Fpasswd",
                 "/static/..%2F..%2F..%2F..%2Fetc%2Fpasswd", "/static/../../../../etc/passwd"):
        r = httpx.get(f"{live.url}{path}", headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code in (404, 422, 400), (path, r.status_code)
        assert b"root:" not in r.content
    # through a tampered database row: the stored path is resolved inside the data directory or refused
    db = sqlite3.connect(live.data_dir / "grainlab.sqlite", timeout=30)
    original = db.execute("SELECT result_path FROM cases WHERE id=?", (case["id"],)).fetchone()[0]
    outside = tmp_path / "secret.txt"
    outside.write_text("root:x:0:0 secret\n")
    (live.data_dir / "results" / "link-out").symlink_to(outside)
    try:
        for bad in ("../../../../../../etc/passwd", "/etc/passwd", "results/link-out", str(outside)):
            db.execute("UPDATE cases SET result_path=? WHERE id=?", (bad, case["id"]))
            db.commit()
            r = httpx.get(f"{live.url}/api/cases/{case['id']}/result.nc")
            assert r.status_code == 404 and b"root:" not in r.content, (bad, r.status_code)
    finally:
        db.execute("UPDATE cases SET result_path=? WHERE id=?", (original, case["id"]))
        db.commit()
        db.close()
    assert httpx.get(f"{live.url}/api/cases/{case['id']}/result.nc").status_code == 200
    # and storage.files.resolve itself
    import os

    os.environ["GRAINLAB_DATA_DIR"] = str(live.data_dir)
    get_settings.cache_clear()
    try:
        for bad in ("../x", "/etc/passwd", "results/../../x", "results/link-out"):
            with pytest.raises(files.StorageError):
                files.resolve(bad)
        with pytest.raises(files.StorageError):
            files.specimen_path("../../x")
    finally:
        os.environ.pop("GRAINLAB_DATA_DIR")
        get_settings.cache_clear()
    record("security", "downloads escaping the data directory (URLs, tampered rows, symlinks)", requests=12,
           let_in=0)


def test_yade_childrens_servers_are_out_of_reach(live):
    """YADE's launcher opens an XMLRPC server (21000+, on every interface, unauthenticated) and a Python
    prompt (9000+); the worker starts it so that it opens neither (and, where it may, in a network
    namespace of its own): a running child has no listening socket in the host's namespace."""
    study = submit(live, {"axial_strain_max": 0.08}, name="ports")
    wait_for(lambda: running_case(live, study["id"]), 120, "a running case", step=0.2)
    # a running case has no child for a moment: before its first spawn and between preparation and run
    out = wait_for(lambda: subprocess.run(["pgrep", "-f", f"{live.data_dir}/work/"], capture_output=True,
                                          text=True).stdout.split(), 60, "a YADE child", step=0.1)
    time.sleep(1.5)  # the servers open right after start-up
    for pid in map(int, out):
        assert not listening_ports(pid), f"child {pid} listens on {listening_ports(pid)} in the host namespace"
    assert live.wait_study(study["id"], timeout=180)["state"] == "done"
    record("security", "YADE child XMLRPC/Python prompt reachable from the host", requests=1, let_in=0)


@pytest.fixture(scope="module")
def proxied(tmp_path_factory, redis_url):
    """The API alone behind a (pretend) reverse proxy on 127.0.0.1 that serves it as grainlab.example.org."""
    s = _api_only(tmp_path_factory.mktemp("proxied"), GRAINLAB_TRUSTED_PROXIES="127.0.0.1/32",
                  GRAINLAB_ALLOWED_HOSTS="grainlab.example.org", GRAINLAB_AUTH_FAILURES_PER_MIN="5")
    yield s
    s.stop_all()


def test_only_requests_naming_this_service_are_answered(guarded):
    """DNS rebinding: a page of evil.example whose name now resolves to 127.0.0.1 sends Host: evil.example."""
    reader = {"Authorization": "Bearer reader-token"}
    refused = ["evil.example", f"evil.example:{guarded.port}", f"127.0.0.1.evil.example:{guarded.port}",
               "localhost.evil.example"]
    for host in refused:
        for path in ("/api/studies", "/", "/openapi.json"):
            r = httpx.get(f"{guarded.url}{path}", headers={**reader, "Host": host}, timeout=10)
            assert r.status_code == 400, (host, path, r.status_code)
            assert "GRAINLAB_ALLOWED_HOSTS" in r.json()["detail"] and host in r.json()["detail"]
            assert r.headers["x-content-type-options"] == "nosniff"
    for host in (f"127.0.0.1:{guarded.port}", f"localhost:{guarded.port}", "localhost", f"[::1]:{guarded.port}"):
        assert httpx.get(f"{guarded.url}/api/studies", headers={**reader, "Host": host}).status_code == 200, host
    record("security", "DNS rebinding: requests naming another Host", requests=len(refused) * 3, let_in=0)


def test_a_client_cannot_vouch_for_its_own_origin(guarded):
    """X-Forwarded-Host from a client that is no configured proxy is ignored (it made a foreign Origin pass)."""
    auth = {"Authorization": f"Bearer {TOKEN}"}
    for origin, forwarded in (("https://evil.example", "evil.example"),
                              (f"http://evil.example:{guarded.port}", f"evil.example:{guarded.port}")):
        r = httpx.post(f"{guarded.url}/api/studies/preview", json=SPEC,
                       headers={**auth, "Origin": origin, "X-Forwarded-Host": forwarded})
        assert r.status_code == 403 and "cross-site" in r.json()["detail"], (origin, r.status_code, r.text)
    record("security", "cross-site writes vouched for by a client's X-Forwarded-Host", requests=2, let_in=0)


def test_a_configured_proxy_is_believed(proxied):
    """Behind GRAINLAB_TRUSTED_PROXIES the forwarded Host is the one checked, and the site's own page may write."""
    site = {"Host": f"127.0.0.1:{proxied.port}", "X-Forwarded-Host": "grainlab.example.org",
            "X-Forwarded-Proto": "https", "Origin": "https://grainlab.example.org"}
    assert httpx.post(f"{proxied.url}/api/studies/preview", json=SPEC, headers=site).status_code == 200
    assert httpx.get(f"{proxied.url}/api/studies", headers={"Host": "grainlab.example.org"}).status_code == 200
    rebound = {**site, "X-Forwarded-Host": "evil.example", "Origin": "https://evil.example"}
    assert httpx.post(f"{proxied.url}/api/studies/preview", json=SPEC, headers=rebound).status_code == 400
    foreign = {**site, "Origin": "https://evil.example"}
    assert httpx.post(f"{proxied.url}/api/studies/preview", json=SPEC, headers=foreign).status_code == 403


def test_tokens_are_never_taken_from_a_url_nor_logged(guarded):
    """A token in a query string was accepted, and uvicorn's access log kept it in plain text."""
    for method, path in (("GET", "/api/studies?token=reader-token"),
                         ("GET", "/api/cases/1/result.nc?access_token=reader-token&x=1"),
                         ("POST", f"/api/studies/1/cancel?token={TOKEN}")):
        r = httpx.request(method, f"{guarded.url}{path}", timeout=10)
        assert r.status_code == 400 and "Authorization" in r.json()["detail"], (path, r.status_code, r.text)
    log = wait_for(lambda: (t := (guarded.data_dir / "api.log").read_text()) and "/api/studies/1/cancel?" in t and t,
                   10, "the access log's lines")
    assert "reader-token" not in log and TOKEN not in log
    assert "/api/studies?token=[redacted]" in log
    record("security", "tokens in a URL (accepted? written to the access log?)", requests=3, let_in=0)


@pytest.fixture(scope="module")
def limited(tmp_path_factory, redis_url):
    """The API alone, with no proxy trusted and 5 failed authentications a minute per address."""
    s = _api_only(tmp_path_factory.mktemp("limited"), GRAINLAB_AUTH_FAILURES_PER_MIN="5")
    yield s
    s.stop_all()


def _from(address: str) -> httpx.Client:
    """A client whose connections leave from ``address`` (any 127.x.y.z reaches a loopback server)."""
    return httpx.Client(transport=httpx.HTTPTransport(local_address=address), timeout=10)


def test_failed_authentications_are_limited_per_address(limited, proxied):
    guesses = 20
    with _from("127.0.0.1") as c:
        answers = [c.post(f"{limited.url}/api/studies/1/cancel",
                          headers={"Authorization": f"Bearer guess-{i}", "X-Forwarded-For": f"10.0.0.{i}"})
                   for i in range(guesses)]  # a forged X-Forwarded-For does not make a new address
        codes = [r.status_code for r in answers]
        assert codes == [401] * 5 + [429] * (guesses - 5), codes
        last = answers[-1]
        assert 1 <= int(last.headers["retry-after"]) <= 60 and "failed authentications" in last.json()["detail"]
        # while limited even the right token is refused unread, so a guess past the limit learns nothing
        assert c.get(f"{limited.url}/api/studies", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 429
        assert c.post(f"{limited.url}/api/studies/1/cancel").status_code == 401  # no credentials: nothing guessed
    with _from("127.0.0.2") as c:  # another address has its own count
        assert c.post(f"{limited.url}/api/studies/99/cancel",
                      headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 404  # past auth: no study 99
    # behind a configured proxy the forwarded address is the one counted
    for client, expected in (("203.0.113.7", [401] * 5 + [429] * 3), ("203.0.113.8", [401])):
        codes = [httpx.post(f"{proxied.url}/api/studies/1/cancel", timeout=10,
                            headers={"Authorization": "Bearer nope", "X-Forwarded-For": client}).status_code
                 for _ in expected]
        assert codes == expected, (client, codes)
    record("security", "token guessing (20 wrong tokens from one address, limit 5/min)", requests=guesses,
           let_in=0, limited=guesses - 5)


COOKIE = re.compile(r"auth cookie `(?!\[redacted\])")


def test_case_logs_are_for_readers_only_without_paths_or_secrets(live):
    """The log was open to anybody (no read token set), with absolute paths and YADE's prompt cookie."""
    study = submit(live, name="log")
    assert live.wait_study(study["id"], timeout=180)["state"] == "done"
    case = cases_of(live, study["id"])[0]
    ran = case["source_case_id"] if case["cache_hit"] else case["id"]  # an earlier study may have run it
    path = f"{live.url}/api/cases/{ran}/log"
    for headers in ({}, {"Authorization": "Bearer wrong"}):
        assert httpx.get(path, headers=headers, timeout=10).status_code == 401, headers
    r = httpx.get(path, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10)
    assert r.status_code == 200 and "GRAINLAB_PROGRESS" in r.text, r.text[:300]
    # the quiet launch opens no prompt, so no cookie is printed; one from another launcher is redacted
    assert not COOKIE.search(r.text), r.text[:500]
    assert str(live.data_dir) not in r.text and str(ROOT) not in r.text, r.text[:500]
    assert "Running script simulations/scripts/" in r.text
    record("security", "case logs: read without a token, paths and YADE's cookie shown", requests=3, let_in=0)


def test_with_a_read_token_it_opens_the_logs(guarded):
    path = f"{guarded.url}/api/cases/987654/log"
    assert httpx.get(path, timeout=10).status_code == 401
    assert httpx.get(path, headers={"Authorization": "Bearer reader-token"}, timeout=10).status_code == 404


SESSION = "grainlab_session"


def test_the_dashboard_session_cookie_reads_but_never_writes(guarded):
    """The dashboard's login (web/login.py): its cookie authorises reads only, and cannot be forged."""
    study, (case, *_) = synthetic.seed_into(guarded.env, "session", {"beta_r": [0.0, 0.2]})
    assert guarded.log_in("wrong").status_code == 401
    assert guarded.log_in("reader-token").cookies.get(SESSION) is not None
    r = guarded.log_in(TOKEN)  # the write token logs in too, for reads
    session = r.cookies[SESSION]
    assert r.status_code == 204 and "reader-token" not in session and TOKEN not in session
    header = r.headers["set-cookie"].lower()
    assert "httponly" in header and "samesite=strict" in header and "path=/" in header

    with httpx.Client(base_url=guarded.url, cookies={SESSION: session}, timeout=10) as c:
        for path in ("/api/studies", f"/api/studies/{study}", f"/api/studies/{study}/cases",
                     f"/api/cases/{case}", f"/api/cases/{case}/log", f"/api/cases/{case}/result.nc",
                     f"/api/studies/{study}/dataset.nc"):  # download links are navigations: no header
            assert c.get(path).status_code == 200, path
        same_site = {"Origin": guarded.url}  # what the dashboard's own page would send
        for path in (f"/api/studies/{study}/cancel", f"/api/cases/{case}/retry", "/api/studies"):
            r = c.post(path, json={}, headers=same_site)
            assert r.status_code == 401, (path, r.status_code, r.text)
    # a forged or altered value reads nothing
    version, expiry, signature = session.split(".")
    for forged in (f"{version}.{int(expiry) + 3600}.{signature}", f"{version}.{expiry}.{'0' * len(signature)}",
                   "reader-token", TOKEN):
        assert httpx.get(f"{guarded.url}/api/studies", cookies={SESSION: forged}).status_code == 401, forged
    # logout clears the cookie; a token in the URL is refused, never taken
    out = httpx.post(f"{guarded.url}/logout", cookies={SESSION: session})
    assert out.status_code == 204 and 'grainlab_session=""' in out.headers["set-cookie"]
    assert "max-age=0" in out.headers["set-cookie"].lower()
    assert httpx.post(f"{guarded.url}/login?token=reader-token").status_code == 400
    record("security", "writes and forged values with the dashboard's session cookie", requests=7, let_in=0)


def test_failure_reasons_carry_no_paths_or_secrets_and_yade_gets_no_token(tmp_path, redis_url):
    """A failed case's reason (YADE's last lines, shown to every reader) had the same paths and cookie."""
    crash = tmp_path / "crash"
    crash.write_text("#!/bin/sh\necho \"TCP python prompt on localhost:9000, auth cookie \\`kasdey'\"\n"
                     "for a; do last=$a; done\necho \"cannot read $last, token=[$GRAINLAB_API_TOKEN]\" >&2\nexit 7\n")
    crash.chmod(0o755)
    stack = Stack(data_dir=tmp_path / "stack", extra_env={"GRAINLAB_YADE_COMMAND": str(crash)}).start()
    try:
        study = submit(stack, name="crash")
        assert stack.wait_study(study["id"], timeout=120)["state"] == "failed"
        reasons = [c["reason"] for c in cases_of(stack, study["id"])]
    finally:
        stack.stop_all()
    for reason in reasons:
        assert "cannot read work/" in reason and "token=[]" in reason, reason
        assert str(stack.data_dir) not in reason and "kasdey" not in reason and TOKEN not in reason, reason

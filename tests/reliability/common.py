"""Shared by the reliability tests: a private Redis, tiny studies, and the audit that proves nothing was lost.

The audit reads the stack's own database (SQLite under its data directory), not the API, so it sees
what is really stored: every case finished (done, or failed/cancelled with a reason), no result written
twice, every stored file present, readable and matching its recorded sha256, no temporary file left.
Each test then records its figures (``record``) for ``make reliability``'s table.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import httpx

from storage.files import sha256
from tests.stack import Stack, free_port, wait_for

TINY = {"n_particles": 300, "axial_strain_max": 0.03}
FINAL = ("done", "failed", "cancelled")
RECORD_FILE = os.environ.get("GRAINLAB_RELIABILITY_RECORD", "")


def submit(stack: Stack, base: dict | None = None, name: str = "rel", sweep=None, **extra) -> dict:
    body = {"name": name, "kind": "triaxial", "base": {**TINY, **(base or {})}, **extra}
    if sweep:
        body["sweep"] = sweep
    with stack.client() as c:
        r = c.post("/api/studies", json=body)
    assert r.status_code == 201, r.text
    return r.json()


def cases_of(stack: Stack, study_id: int) -> list[dict]:
    with stack.client() as c:
        return c.get(f"/api/studies/{study_id}/cases").json()["items"]


def running_case(stack: Stack, study_id: int):
    return next((x for x in cases_of(stack, study_id) if x["state"] == "running"), None)


def listening_ports(pid: int) -> set[int]:
    """The TCP ports process ``pid`` listens on in this network namespace (``ss``)."""
    out = subprocess.run(["ss", "-Htlnp"], capture_output=True, text=True).stdout
    return {int(line.split()[3].rsplit(":", 1)[1]) for line in out.splitlines() if f"pid={pid}," in line}


def states(stack: Stack, study_id: int) -> dict[str, int]:
    out: dict[str, int] = {}
    for case in cases_of(stack, study_id):
        out[case["state"]] = out.get(case["state"], 0) + 1
    return out


class RedisServer:
    """A private redis-server child on its own port (the machine's shared Redis is never touched)."""

    def __init__(self, workdir: Path, port: int | None = None):
        self.port = port or free_port()
        self.workdir = workdir
        self.proc: subprocess.Popen | None = None
        workdir.mkdir(parents=True, exist_ok=True)

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> "RedisServer":
        log = open(self.workdir / "redis.log", "ab")
        self.proc = subprocess.Popen(["redis-server", "--port", str(self.port), "--bind", "127.0.0.1",
                                      "--save", "", "--appendonly", "no", "--daemonize", "no",
                                      "--dir", str(self.workdir)],
                                     stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)
        wait_for(self.ping, 10, f"redis-server on port {self.port}", step=0.1)
        return self

    def ping(self) -> bool:
        import redis

        try:
            return bool(redis.Redis(port=self.port, socket_timeout=1, socket_connect_timeout=1).ping())
        except redis.RedisError:
            return False

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc is None:
            return
        try:
            self.proc.send_signal(sig)
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)
        except ProcessLookupError:
            pass
        self.proc = None


def _db(stack: Stack) -> sqlite3.Connection:
    conn = sqlite3.connect(f"file:{stack.data_dir / 'grainlab.sqlite'}?mode=ro", uri=True, timeout=30)
    conn.row_factory = sqlite3.Row
    return conn


def audit(stack: Stack, study_ids: list[int], *, allow_failed: bool = False) -> dict:
    """What was lost, duplicated or corrupted in these studies (every count should be 0)."""
    import xarray as xr

    root = stack.data_dir
    conn = _db(stack)
    try:
        marks = ",".join("?" * len(study_ids))
        cases = [dict(r) for r in conn.execute(f"SELECT * FROM cases WHERE study_id IN ({marks})", study_ids)]
        attempts = [dict(r) for r in conn.execute(
            f"SELECT * FROM attempts WHERE case_id IN (SELECT id FROM cases WHERE study_id IN ({marks}))",
            study_ids)]
        specimens = [dict(r) for r in conn.execute(
            f"SELECT * FROM specimens WHERE id IN (SELECT specimen_id FROM cases WHERE study_id IN ({marks}))",
            study_ids)]
    finally:
        conn.close()
    problems: list[str] = []
    unfinished = [c["id"] for c in cases if c["state"] not in FINAL]
    no_reason = [c["id"] for c in cases if c["state"] in ("failed", "cancelled") and not (c["reason"] or "").strip()]
    if unfinished:
        problems.append(f"cases not finished: {unfinished}")
    if no_reason:
        problems.append(f"cases failed without a reason: {no_reason}")
    failed = [c["id"] for c in cases if c["state"] != "done"]
    if failed and not allow_failed:
        problems.append(f"cases not done: {[(c['id'], c['state'], c['reason']) for c in cases if c['state'] != 'done']}")
    duplicates = 0
    for case in cases:
        done_attempts = [a for a in attempts if a["case_id"] == case["id"] and a["outcome"] == "done"]
        running = [a for a in attempts if a["case_id"] == case["id"] and a["outcome"] == "running"]
        result_files = sorted((root / "results" / f"case-{case['id']:08d}").glob("*.nc")) \
            if (root / "results").is_dir() else []
        expected = 0 if case["cache_hit"] or case["state"] != "done" else 1
        if len(done_attempts) > 1 or len(result_files) > expected or running:
            duplicates += 1
            problems.append(f"case {case['id']}: {len(done_attempts)} done attempts, {len(running)} still running, "
                            f"result files {[p.name for p in result_files]}")
    bad_files = 0
    checked = 0
    for case in cases:
        if case["state"] != "done":
            continue
        path = root / case["result_path"]
        checked += 1
        try:
            if sha256(path) != case["checksum"]:
                raise ValueError("checksum differs from the recorded one")
            with xr.open_dataset(path, engine="netcdf4") as ds:
                assert ds.attrs["case_hash"] == case["hash"]
                assert ds.sizes["step"] > 0
        except Exception as exc:  # noqa: BLE001 - every way a file can be bad counts
            bad_files += 1
            problems.append(f"case {case['id']} result {case['result_path']}: {exc!r}")
    for spec in specimens:
        if spec["state"] != "ready":
            continue
        checked += 1
        try:
            if sha256(root / spec["path"]) != spec["checksum"]:
                raise ValueError("checksum differs from the recorded one")
        except Exception as exc:  # noqa: BLE001
            bad_files += 1
            problems.append(f"specimen {spec['id']}: {exc!r}")
    leftovers = [str(p.relative_to(root)) for sub in ("results", "specimens", "datasets") if (root / sub).is_dir()
                 for p in (root / sub).rglob("*.tmp")]
    if leftovers:
        problems.append(f"temporary files left: {leftovers}")
    return {"cases": len(cases), "done": sum(c["state"] == "done" for c in cases),
            "failed": len(failed), "lost": len(unfinished) + len(no_reason), "duplicates": duplicates,
            "bad_files": bad_files + len(leftovers), "files_checked": checked, "attempts": len(attempts),
            "problems": problems}


def record(category: str, what: str, **figures) -> None:
    """Append one line of figures for the reliability report (when it is collecting)."""
    if not RECORD_FILE:
        return
    with open(RECORD_FILE, "a") as fh:
        fh.write(json.dumps({"category": category, "what": what, **figures}) + "\n")


def check(stack: Stack, study_ids: list[int], category: str, what: str, *, allow_failed: bool = False,
          **extra) -> dict:
    """Audit, record the figures, and assert nothing was lost, duplicated or corrupted."""
    report = audit(stack, study_ids, allow_failed=allow_failed)
    record(category, what, **{k: v for k, v in report.items() if k != "problems"}, **extra)
    assert not report["problems"], report["problems"]
    return report


def health(stack: Stack) -> tuple[int, dict]:
    r = httpx.get(f"{stack.url}/api/health", timeout=10)
    return r.status_code, r.json()


def raw_http(stack: Stack, request: bytes, body_chunks=(), timeout: float = 20) -> tuple[int, bytes]:
    """Send bytes as they are (bad headers, chunked bodies) and return the status code and raw answer."""
    import socket

    with socket.create_connection(("127.0.0.1", stack.port), timeout=timeout) as sock:
        sock.sendall(request)
        try:
            for chunk in body_chunks:
                sock.sendall(chunk)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server answered and closed before the whole body was sent: what we want
        answer = b""
        try:
            while b"\r\n\r\n" not in answer or len(answer) < 12:
                data = sock.recv(65536)
                if not data:
                    break
                answer += data
            sock.settimeout(1)
            while True:
                data = sock.recv(65536)
                if not data:
                    break
                answer += data
        except (TimeoutError, socket.timeout, ConnectionResetError):
            pass
    status = int(answer.split(b" ", 2)[1]) if answer.startswith(b"HTTP/") else 0
    return status, answer

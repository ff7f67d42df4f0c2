"""A real, throwaway grainlab stack: a Celery worker and the API as child processes.

Each stack has its own data directory, queue and port, so tests and benchmarks never meet
another stack's work, and uses the machine's real Redis and YADE.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import httpx
from sqlalchemy import create_engine, text

ROOT = Path(__file__).resolve().parent.parent
TOKEN = "test-token"  # a throwaway stack's write token
REDIS_URL = os.environ.get("GRAINLAB_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")  # the Redis its stacks share
PG_URL = os.environ.get("GRAINLAB_TEST_PG_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")


def pg_schema_url() -> str:
    """A fresh schema in the local PostgreSQL `test` database, so that stacks never share tables."""
    schema = f"gl_{uuid.uuid4().hex[:10]}"
    engine = create_engine(PG_URL)
    with engine.begin() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    engine.dispose()
    return f"{PG_URL}?options=-csearch_path%3D{schema}"


def wait_for(predicate, timeout: float, what: str, step: float = 0.3):
    """Poll ``predicate`` until it returns something true (which is returned); TimeoutError otherwise."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    raise TimeoutError(f"{what} not seen within {timeout} s")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stack_env(data_dir: Path, queue: str, database_url: str = "", redis_url: str = REDIS_URL,
              **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update({
        "GRAINLAB_DATA_DIR": str(data_dir), "GRAINLAB_QUEUE": queue, "GRAINLAB_REDIS_URL": redis_url,
        "GRAINLAB_API_TOKEN": TOKEN, "GRAINLAB_DATABASE_URL": database_url,
        "GRAINLAB_HEARTBEAT_S": "1", "GRAINLAB_STALE_AFTER_S": "10", "PYTHONUNBUFFERED": "1",
        "GRAINLAB_AUTH_FAILURES_PER_MIN": "0",  # tests refused on purpose; the limit's own test turns it on
    })
    env.update(extra)
    return env


@dataclass
class Stack:
    data_dir: Path
    database_url: str = ""
    queue: str = field(default_factory=lambda: f"test-{uuid.uuid4().hex[:10]}")
    port: int = field(default_factory=free_port)
    extra_env: dict[str, str] = field(default_factory=dict)
    redis_url: str = REDIS_URL
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def env(self) -> dict[str, str]:
        return stack_env(self.data_dir, self.queue, self.database_url, self.redis_url, **self.extra_env)

    def client(self, token: str | None = TOKEN) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=30)

    def log_in(self, token: str) -> httpx.Response:
        """The dashboard's login (POST /login, the token in the header); its cookie is in the answer."""
        return httpx.post(f"{self.url}/login", headers={"Authorization": f"Bearer {token}"}, timeout=10)

    def _spawn(self, name: str, argv: list[str], env: dict[str, str] | None = None) -> subprocess.Popen:
        log = open(self.data_dir / f"{name}.log", "ab")
        proc = subprocess.Popen(argv, cwd=ROOT, env={**self.env, **(env or {})}, stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        self.procs[name] = proc
        return proc

    def start_worker(self, name: str = "worker", **env: str) -> subprocess.Popen:
        """A Celery worker of this stack's queue; ``env``: settings of this worker alone
        (GRAINLAB_YADE_VERSION="..." makes one of a mixed fleet, say)."""
        return self._spawn(name, [sys.executable, "-m", "celery", "-A", "workers.app", "worker", "--loglevel=INFO",
                                  "--concurrency=1", "--prefetch-multiplier=1", "-Q", self.queue,
                                  "--hostname", f"{name}-{self.queue}@%h", "--without-gossip", "--without-mingle"],
                           env)

    def start_pilot(self, ends_at: float, name: str = "pilot") -> subprocess.Popen:
        """What a Slurm job of ``grainlab workers slurm`` runs (workers/pilot.py), without Slurm: a worker
        of this stack's queue that ends at ``ends_at`` (epoch seconds, as the job's script sets it)."""
        return self._spawn(name, [sys.executable, "-m", "workers.pilot", "--concurrency", "1"],
                           {"GRAINLAB_WORKER_ENDS_AT": f"{ends_at:.3f}"})

    def start_api(self, workers: int = 1) -> subprocess.Popen:
        """uvicorn serving the API; workers > 1: that many processes on the one port (as bin/stack's
        GRAINLAB_API_WORKERS)."""
        more = ["--workers", str(workers)] if workers > 1 else []
        return self._spawn("api", [sys.executable, "-m", "uvicorn", "api.main:app", "--host", "127.0.0.1",
                                   "--port", str(self.port), "--no-proxy-headers", *more])

    def stop(self, name: str, sig: int = signal.SIGTERM) -> None:
        proc = self.procs.pop(name, None)
        if proc is None:
            return
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)

    def stop_all(self) -> None:
        for name in list(self.procs):
            self.stop(name)

    def wait_healthy(self, timeout: float = 60) -> dict:
        deadline = time.monotonic() + timeout
        last: object = None
        while time.monotonic() < deadline:
            try:
                r = httpx.get(f"{self.url}/api/health", timeout=2)
                last = r.json()
                if r.status_code == 200:
                    return last
            except httpx.HTTPError as exc:
                last = exc
            time.sleep(0.3)
        raise TimeoutError(f"stack not healthy after {timeout} s: {last}; logs in {self.data_dir}")

    def start(self) -> "Stack":
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.start_worker()
        self.start_api()
        try:
            self.wait_healthy()
        except BaseException:  # a stack that never came up leaves no process behind
            self.stop_all()
            raise
        return self

    def start_api_alone(self) -> "Stack":
        """The API without a worker, once it answers: for tests that read and refuse, never run a case."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.start_api()

        def answers() -> bool:
            try:
                return httpx.get(f"{self.url}/openapi.json", timeout=2).status_code == 200
            except httpx.HTTPError:
                return False

        try:
            wait_for(answers, 60, "the API answering")
        except BaseException:
            self.stop_all()
            raise
        return self

    def wait_study(self, study_id: int, timeout: float = 600, until=("done", "failed", "cancelled")) -> dict:
        deadline = time.monotonic() + timeout
        with self.client() as c:
            while time.monotonic() < deadline:
                study = c.get(f"/api/studies/{study_id}").json()
                if study["state"] in until:
                    return study
                time.sleep(0.5)
        raise TimeoutError(f"study {study_id} not finished after {timeout} s: {study}")

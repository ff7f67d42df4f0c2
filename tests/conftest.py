"""Fixtures: real Redis, real databases (SQLite and PostgreSQL), a real stack."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest
import redis

from tests.stack import REDIS_URL, TOKEN, Stack, pg_schema_url


@pytest.fixture(scope="session")
def redis_url() -> str:
    client = redis.Redis.from_url(REDIS_URL, socket_timeout=2)
    try:
        client.ping()
    except redis.RedisError as exc:  # `make test` starts one; say so rather than skip
        pytest.fail(f"no Redis at {REDIS_URL} ({exc}); run the suite with `make test`")
    return REDIS_URL


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path) -> str:
    """Each storage test runs against both backends."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'grainlab.sqlite'}"
    return pg_schema_url()


@pytest.fixture
def settings_env(monkeypatch, tmp_path, database_url, redis_url):
    """Point the in-process settings at a temporary data dir, a fresh database and a unique queue."""
    from core.config import get_settings
    from storage.db import reset_engine

    monkeypatch.setenv("GRAINLAB_DATA_DIR", str(tmp_path / "var"))
    monkeypatch.setenv("GRAINLAB_DATABASE_URL", database_url)
    monkeypatch.setenv("GRAINLAB_REDIS_URL", redis_url)
    monkeypatch.setenv("GRAINLAB_API_TOKEN", TOKEN)
    monkeypatch.setenv("GRAINLAB_QUEUE", f"test-{uuid.uuid4().hex[:10]}")
    get_settings.cache_clear()
    reset_engine()
    settings = get_settings()
    yield settings
    get_settings.cache_clear()
    reset_engine()
    _drop_queue(settings.queue)


def _drop_queue(queue: str) -> None:
    """Delete a test queue's messages (nobody consumes an in-process test's queue)."""
    client = redis.Redis.from_url(REDIS_URL)
    client.delete(queue, *[f"{queue}:{p}" for p in range(1, 10)])
    client.close()


@pytest.fixture(scope="session")
def stack(tmp_path_factory, redis_url):
    """One live stack (worker + API, SQLite) shared by the end-to-end tests."""
    s = Stack(data_dir=tmp_path_factory.mktemp("stack"))
    s.start()
    yield s
    s.stop_all()
    _drop_queue(s.queue)


@pytest.fixture(scope="session")
def pg_stack(tmp_path_factory, redis_url):
    """The same stack on PostgreSQL."""
    s = Stack(data_dir=tmp_path_factory.mktemp("pgstack"), database_url=pg_schema_url())
    s.start()
    yield s
    s.stop_all()
    _drop_queue(s.queue)


@pytest.fixture
def umask():
    """``umask(mask)`` sets this process's umask for the test; the old one comes back after."""
    old = os.umask(0o022)
    yield os.umask
    os.umask(old)


@pytest.fixture
def auth() -> dict[str, str]:
    return {"Authorization": f"Bearer {TOKEN}"}


os.environ.setdefault("GRAINLAB_ENVIRONMENT", "test")
# Every YADE child of the suite waits for free cores (tests/bin/yade), whoever starts it.
os.environ["PATH"] = os.pathsep.join([str(Path(__file__).parent / "bin"), os.environ.get("PATH", "")])


def pytest_configure(config):
    from tests import budget

    budget.register(config)

# CI runs the property tests on Hypothesis's fixed examples, so a run that lands does not depend on
# the draw; elsewhere each run draws anew and can find what the fixed draw misses.
from hypothesis import settings as hypothesis_settings  # noqa: E402

hypothesis_settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    hypothesis_settings.load_profile("ci")

"""Engine and sessions for the metadata database (SQLite by default, any SQLAlchemy URL)."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import lru_cache
from typing import TypeVar

from sqlalchemy import create_engine, event, exc
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from core.config import get_settings

T = TypeVar("T")


def make_engine(url: str) -> Engine:
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record):  # WAL: readers never block the writer
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.close()

        return engine
    return create_engine(url, pool_pre_ping=True, pool_size=10, max_overflow=20,
                         connect_args=NETWORK_TIMEOUTS if url.startswith("postgresql") else {})


# libpq's: a cut link to the database shows as an error within seconds instead of TCP's minutes
NETWORK_TIMEOUTS = {"connect_timeout": 5, "tcp_user_timeout": 10_000, "keepalives": 1, "keepalives_idle": 10,
                    "keepalives_interval": 5, "keepalives_count": 3}
UNREACHABLE = (exc.OperationalError, exc.InterfaceError)  # what a lost or refused connection raises


def why_unreachable(error: Exception) -> str:
    """The first line of the driver's message (its address and reason), for a log line."""
    return str(getattr(error, "orig", None) or error).strip().splitlines()[0][:200]


def retried(action: Callable[[], T], *, what: str, patience_s: float, log: logging.Logger) -> T:
    """``action()``, tried again with backoff (1, 2, 4 ... 30 s) while the database cannot be reached,
    for up to ``patience_s``; then its last error is raised."""
    deadline, delay = time.monotonic() + patience_s, 1.0
    while True:
        try:
            return action()
        except UNREACHABLE as error:
            if time.monotonic() + delay > deadline:
                raise
            log.warning("the database is unreachable (%s); %s again in %.0f s", why_unreachable(error), what, delay)
            time.sleep(delay)
            delay = min(2 * delay, 30.0)


_init_lock = threading.Lock()


@lru_cache
def _engine() -> Engine:
    settings = get_settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    engine = make_engine(settings.sqlalchemy_url)
    from .migrate import prepare

    try:
        for attempt in range(5):  # another process (API, worker) may be creating the same tables right now
            try:
                prepare(engine)  # an empty database is created at the head revision; another one refused
                break
            except (exc.OperationalError, exc.ProgrammingError, exc.IntegrityError):
                if attempt == 4:
                    raise
                time.sleep(0.2 * (attempt + 1))
    except BaseException:
        engine.dispose()  # not cached: the next call opens another
        raise
    return engine


def get_engine() -> Engine:
    """The engine, its tables created once (threads of one process wait for the first); a database at
    another schema revision raises storage.migrate.SchemaMismatch."""
    with _init_lock:
        return _engine()


@lru_cache
def _factory() -> sessionmaker[Session]:
    return sessionmaker(bind=get_engine(), expire_on_commit=False)


@contextmanager
def session_scope() -> Iterator[Session]:
    """A session that commits on success and rolls back on error."""
    session = _factory()()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


def reset_engine() -> None:
    """Forget the engine (after a fork, or when the settings changed)."""
    _engine.cache_clear()
    _factory.cache_clear()

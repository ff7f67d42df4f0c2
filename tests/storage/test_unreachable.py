"""storage.db.retried: a write tried again while the database cannot be reached (a real refused
connection: PostgreSQL's driver pointed at a port nothing listens on), then given up on."""

from __future__ import annotations

import logging
import time

import pytest
from sqlalchemy import text

from storage.db import UNREACHABLE, make_engine, retried
from tests.stack import PG_URL, free_port

log = logging.getLogger("test")


def _select_one(url: str) -> int:
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return conn.execute(text("SELECT 1")).scalar_one()
    finally:
        engine.dispose()


def test_a_write_is_tried_again_until_the_database_answers(caplog):
    dead = f"postgresql+psycopg://postgres@127.0.0.1:{free_port()}/test"
    urls = [dead, dead, PG_URL]  # refused twice, then reachable
    with caplog.at_level(logging.WARNING, logger="test"):
        assert retried(lambda: _select_one(urls.pop(0)), what="selecting", patience_s=60, log=log) == 1
    assert urls == []
    assert [r.getMessage().startswith("the database is unreachable") for r in caplog.records] == [True, True]


def test_it_gives_up_after_its_patience():
    dead = f"postgresql+psycopg://postgres@127.0.0.1:{free_port()}/test"
    tries = []
    started = time.monotonic()
    with pytest.raises(UNREACHABLE):
        retried(lambda: tries.append(1) or _select_one(dead), what="selecting", patience_s=2.5, log=log)
    # tried at 0 s and after 1 s; a third try after 2 s more would end past the patience
    assert len(tries) == 2 and time.monotonic() - started < 2.5

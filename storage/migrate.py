"""The metadata database's schema under Alembic (storage/MIGRATIONS.md).

Revisions live in storage/migrations/versions/. The API and the workers call :func:`prepare` when
they open the database: a brand-new empty one is created from the models and stamped at the head
revision; one at another revision is refused (:class:`SchemaBehind`, :class:`SchemaAhead`) until
``make migrate`` (``python -m storage.migrate upgrade head``) has brought it to the code's head.
``python -m storage.migrate`` takes every alembic command, configured here rather than by an ini file,
so it works from an installed package too.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

from alembic.config import CommandLine, Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from alembic.util import CommandError
from sqlalchemy import inspect, text
from sqlalchemy.engine import Connection, Engine

MIGRATIONS = Path(__file__).resolve().with_name("migrations")
UPGRADE_COMMAND = "make migrate"


class SchemaMismatch(RuntimeError):
    """The database's schema revision is not the one this code was written for."""

    def __init__(self, message: str, database: str | None, code: str):
        super().__init__(message)
        self.database = database
        self.code = code


class SchemaBehind(SchemaMismatch):
    """An older schema (or a database made before migrations): ``make migrate`` upgrades it."""


class SchemaAhead(SchemaMismatch):
    """A revision this code does not know: a newer grainlab has upgraded the database."""


def alembic_config(url: str | None = None, connection: Connection | None = None) -> Config:
    """Alembic's configuration, built in code. ``url`` (else the settings' database) or an open
    ``connection`` is what env.py migrates; they go in attributes, so a '%' in a URL is no ini syntax."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    # new revision files are named <revision id>_<message>.py
    config.set_main_option("file_template", "%%(rev)s_%%(slug)s")
    config.attributes["url"] = url
    config.attributes["connection"] = connection
    return config


@lru_cache
def _script() -> ScriptDirectory:
    return ScriptDirectory.from_config(alembic_config())


def head_revision() -> str:
    """The revision this code's models are at."""
    head = _script().get_current_head()
    assert head is not None, "storage/migrations/versions/ has no revision"
    return head


def current_revision(conn: Connection) -> str | None:
    """The database's revision; None when it has none (empty, or made before migrations)."""
    return MigrationContext.configure(conn).get_current_revision()


def _known(revision: str) -> bool:
    try:
        return _script().get_revision(revision) is not None
    except CommandError:  # alembic's ResolutionError, for a revision no file defines
        return False


def _where(conn: Connection) -> str:
    return conn.engine.url.render_as_string(hide_password=True)


def check(conn: Connection, revision: str | None) -> None:
    """Raise unless ``revision`` (the database's) is the code's head."""
    head = head_revision()
    if revision == head:
        return
    where = _where(conn)
    if revision is None or _known(revision):
        was = revision or "none (its tables were made before schema migrations)"
        raise SchemaBehind(
            f"the database {where} is at schema revision {was}, behind this code's revision {head}: "
            f"run `{UPGRADE_COMMAND}` to upgrade it (python -m storage.migrate upgrade head, with the "
            "same GRAINLAB_* settings)", revision, head)
    raise SchemaAhead(
        f"the database {where} is at schema revision {revision}, newer than this code's revision {head} "
        "(a newer grainlab has upgraded it): run that version, or downgrade the database with it "
        f"(python -m storage.migrate downgrade {head})", revision, head)


@contextmanager
def _creation_lock(conn: Connection):
    """Hold the database's creation lock in a transaction: one process at a time creates the tables."""
    if conn.dialect.name == "sqlite":
        # the driver begins no transaction before DDL; BEGIN IMMEDIATE takes the write lock now, so a
        # second process waits (busy timeout) and then finds the tables and their revision
        conn.exec_driver_sql("BEGIN IMMEDIATE")
    elif conn.dialect.name == "postgresql":
        # per schema: the suite's databases are schemas of one database
        conn.execute(text("SELECT pg_advisory_xact_lock(hashtext('grainlab schema ' || current_schema()))"))
    try:
        yield
        conn.commit()
    except BaseException:
        conn.rollback()
        raise


def prepare(engine: Engine) -> None:
    """Make ``engine``'s database usable by this code, or refuse it (SchemaMismatch).

    At the head revision: nothing to do (one query). Empty: the models' tables are created and stamped
    at the head revision, in one transaction, by the one process holding the creation lock. Otherwise
    the database is left alone and refused.
    """
    from .models import Base

    with engine.connect() as conn:
        revision = current_revision(conn)
        if revision is None:
            conn.rollback()  # end the implicit transaction of the reads: the lock's begins here
            with _creation_lock(conn):
                revision = current_revision(conn)
                ours = set(Base.metadata.tables)
                if revision is None and not ours & set(inspect(conn).get_table_names()):
                    Base.metadata.create_all(conn)
                    MigrationContext.configure(conn).stamp(_script(), "head")
                    return
        check(conn, revision)


def upgrade(url: str | None = None, revision: str = "head") -> None:
    """``alembic upgrade``: the database at ``url`` (else the settings') to ``revision``."""
    from alembic import command

    command.upgrade(alembic_config(url), revision)


def main(argv: Sequence[str] | None = None) -> None:
    """alembic's command line on grainlab's database (GRAINLAB_DATABASE_URL, else the SQLite file of
    GRAINLAB_DATA_DIR): ``python -m storage.migrate upgrade head``, ``current``, ``history``,
    ``revision --autogenerate -m MESSAGE``..."""
    import logging

    from core.config import get_settings

    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    logging.getLogger("alembic.runtime.migration").setLevel(logging.INFO)  # each revision it runs
    cli = CommandLine(prog="python -m storage.migrate")
    options = cli.parser.parse_args(argv)
    if not hasattr(options, "cmd"):
        cli.parser.error("too few arguments")
    get_settings().data_dir.mkdir(parents=True, exist_ok=True)  # the default SQLite file's folder
    if options.cmd[0].__name__ == "upgrade":
        _refuse_newer(get_settings().sqlalchemy_url)
    config = alembic_config()
    config.cmd_opts = options
    cli.run_cmd(config, options)


def _refuse_newer(url: str) -> None:
    """Exit naming both revisions when the database is newer than the code (alembic would only say
    it cannot locate the database's revision)."""
    from .db import make_engine

    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            revision = current_revision(conn)
            if revision is not None and not _known(revision):
                check(conn, revision)
    except SchemaAhead as exc:
        sys.exit(f"refusing to upgrade: {exc}")
    finally:
        engine.dispose()


if __name__ == "__main__":
    main(sys.argv[1:])

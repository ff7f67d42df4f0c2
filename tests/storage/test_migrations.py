"""Schema migrations (storage/MIGRATIONS.md) on both backends: a database of the last release is
upgraded with nothing lost, the models and the head revision agree, a database at another revision
is refused naming both revisions, and processes starting at once on an empty database create it once."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from datetime import datetime, timedelta, timezone

import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy.orm import Session

from storage import migrate
from storage.db import make_engine
from storage.models import Base
from tests.stack import PG_URL, ROOT, Stack, wait_for

from . import release_models as release

T0 = datetime(2026, 12, 1, 8, 30, 15, 123456, tzinfo=timezone.utc)


@pytest.fixture(autouse=True)
def _drop_pg_schema(request):
    """The PostgreSQL schema a test was given goes when it ends."""
    yield
    url = request.node.funcargs.get("database_url", "")
    if "search_path%3D" in url:
        engine = sa.create_engine(PG_URL)
        with engine.begin() as conn:
            conn.execute(sa.text(f'DROP SCHEMA IF EXISTS "{url.rpartition("%3D")[2]}" CASCADE'))
        engine.dispose()


def _at(minutes: float) -> datetime:
    return T0 + timedelta(minutes=minutes)


def _fill_release_database(engine: sa.Engine) -> None:
    """Studies, specimens, cases in every state and their attempts, as the release wrote them."""
    spec = {"name": "β_r sweep", "kind": "triaxial", "base": {"n_particles": 1000},
            "sweep": {"grid": {"beta_r": [0.0, 0.2]}}}
    with Session(engine) as s:
        sweep = release.Study(name="β_r sweep", kind="triaxial", spec=spec, swept=["beta_r"], priority=3,
                              created_at=_at(0), cancel_requested=False, dataset_key="ab" * 32)
        impacts = release.Study(name="impacts", kind="impact", spec={"name": "impacts", "kind": "impact"},
                                swept=[], priority=0, created_at=_at(1), cancel_requested=True)
        s.add_all([
            sweep, impacts,
            release.Specimen(id="s" * 64, kind="triaxial", params={"n_particles": 1000, "porosity": 0.41},
                             state="ready", path="specimens/ss/s.yade.gz", checksum="c" * 64,
                             info={"porosity": 0.4102, "radius": [0.001, 0.002]}, worker="w1@host",
                             heartbeat_at=_at(2), created_at=_at(0.5)),
            release.Specimen(id="t" * 64, kind="impact", params={"layer": [7.4, 7.4, 3.89]}, state="failed",
                             info={}, reason="deposition did not settle", created_at=_at(1.5)),
        ])
        s.flush()
        done = release.Case(study=sweep, kind="triaxial", hash="1" * 64, params={"beta_r": 0.0},
                            point={"beta_r": 0.0}, state="done", progress=1.0,
                            status={"phase": "shear", "iteration": 40000}, specimen_id="s" * 64,
                            summary={"peak_deviatoric_stress": 312.5e3}, result_path="results/11/1.nc",
                            checksum="d" * 64, priority=3, created_at=_at(0), updated_at=_at(30))
        running = release.Case(study=sweep, kind="triaxial", hash="2" * 64, params={"beta_r": 0.2},
                               point={"beta_r": 0.2}, state="running", progress=0.37,
                               status={"phase": "shear", "eta_s": 812.0}, specimen_id="s" * 64, priority=3,
                               created_at=_at(0), updated_at=_at(31))
        failed = release.Case(study=impacts, kind="impact", hash="4" * 64, params={"v": 10}, point={},
                              state="failed", specimen_id="t" * 64,
                              reason="specimen failed: deposition did not settle", created_at=_at(1),
                              updated_at=_at(5))
        s.add_all([done, running, failed])
        s.flush()
        s.add_all([
            release.Case(study=sweep, kind="triaxial", hash="1" * 64, params={"beta_r": 0.0},
                         point={"beta_r": 0.0}, state="done", progress=1.0, cache_hit=True, source_case_id=done.id,
                         summary={"peak": 1}, result_path="results/11/1.nc", created_at=_at(32), updated_at=_at(32)),
            release.Case(study=impacts, kind="impact", hash="5" * 64, params={"v": 20}, point={},
                         state="cancelled", created_at=_at(1), updated_at=_at(6)),
            release.Case(study=impacts, kind="impact", hash="6" * 64, params={"v": 30}, point={}, state="queued",
                         created_at=_at(1), updated_at=_at(1)),
            release.Attempt(case=done, number=1, worker="w1@host", started_at=_at(3), heartbeat_at=_at(9),
                            ended_at=_at(20), outcome="lost", reason="no heartbeat for 30 s"),
            release.Attempt(case=done, number=2, worker="w2@host", started_at=_at(21), heartbeat_at=_at(30),
                            ended_at=_at(30), outcome="done", log_path="logs/1-2.log"),
            release.Attempt(case=running, number=1, worker="w1@host", started_at=_at(22), heartbeat_at=_at(31)),
            release.Attempt(case=failed, number=1, worker="w2@host", started_at=_at(2), heartbeat_at=_at(4),
                            ended_at=_at(5), outcome="failed", reason="YADE exited with 1", log_path="logs/4-1.log"),
        ])
        s.commit()


def _rows(engine: sa.Engine, metadata: sa.MetaData) -> dict[str, list[dict]]:
    """Every row of the release's tables, its columns read through ``metadata``'s, in primary-key order."""
    out = {}
    with engine.connect() as conn:
        for name, old in release.Base.metadata.tables.items():
            table = metadata.tables[name]
            query = sa.select(*(table.c[c.name] for c in old.columns)).order_by(*table.primary_key.columns)
            out[name] = [dict(r._mapping) for r in conn.execute(query)]
    return out


def _revision(engine: sa.Engine) -> str | None:
    with engine.connect() as conn:
        return migrate.current_revision(conn)


def _differences(engine: sa.Engine, metadata: sa.MetaData = Base.metadata) -> list:
    """What alembic's autogenerate would write into a revision: the models against the database."""
    with engine.connect() as conn:
        return compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), metadata)


def _run_migrate(database_url: str, tmp_path, *args: str) -> subprocess.CompletedProcess:
    """`python -m storage.migrate ARGS` as `make migrate` runs it, on ``database_url``."""
    env = {**os.environ, "GRAINLAB_DATABASE_URL": database_url, "GRAINLAB_DATA_DIR": str(tmp_path / "var")}
    return subprocess.run([sys.executable, "-m", "storage.migrate", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)


def test_a_release_database_is_upgraded_with_nothing_lost(database_url, tmp_path):
    engine = make_engine(database_url)
    try:
        release.Base.metadata.create_all(engine)
        _fill_release_database(engine)
        before = _rows(engine, release.Base.metadata)
        assert [len(before[t]) for t in ("studies", "specimens", "cases", "attempts")] == [2, 2, 6, 4]
        with pytest.raises(migrate.SchemaBehind, match="make migrate"):  # no revision: made before migrations
            migrate.prepare(engine)

        done = _run_migrate(database_url, tmp_path, "upgrade", "head")
        assert done.returncode == 0, done.stderr
        assert "0001 -> 0002" in done.stderr  # alembic says what it ran

        assert _revision(engine) == migrate.head_revision()
        assert _rows(engine, Base.metadata) == before  # every row, every column of the release, as it was
        indexes = {i["name"]: i["column_names"] for i in sa.inspect(engine).get_indexes("cases")}
        assert indexes["ix_cases_study_updated"] == ["study_id", "updated_at"]
        assert _differences(engine) == []  # the upgraded release is the models' schema
        migrate.prepare(engine)  # now accepted

        from storage.models import Attempt, Case

        with Session(engine) as s:  # the code's models read and write it
            case = s.scalars(sa.select(Case).where(Case.hash == "1" * 64, Case.cache_hit.is_(False))).one()
            assert case.study.name == "β_r sweep" and [a.outcome for a in case.attempts] == ["lost", "done"]
            assert case.updated_at == _at(30) and case.specimen_id == "s" * 64
            queued = s.scalars(sa.select(Case).where(Case.state == "queued")).one()
            s.add(Attempt(case=queued, number=1, worker="w3@host"))
            s.commit()

        again = _run_migrate(database_url, tmp_path, "upgrade", "head")  # at head: nothing to do
        assert again.returncode == 0 and "Running upgrade" not in again.stderr, again.stderr
    finally:
        engine.dispose()


def test_a_database_made_by_create_all_before_migrations_keeps_its_index(database_url, tmp_path):
    """Code between the release and migrations created the index already: the upgrade adopts it."""
    engine = make_engine(database_url)
    try:
        Base.metadata.create_all(engine)
        done = _run_migrate(database_url, tmp_path, "upgrade", "head")
        assert done.returncode == 0, done.stderr
        assert _revision(engine) == migrate.head_revision() and _differences(engine) == []
    finally:
        engine.dispose()


def test_the_models_and_the_head_revision_agree(database_url):
    """Fails when a model changed without a revision: `make revision M=...` writes one (storage/MIGRATIONS.md)."""
    migrate.upgrade(database_url)  # an empty database, through every revision
    engine = make_engine(database_url)
    try:
        assert _revision(engine) == migrate.head_revision()
        assert _differences(engine) == []
        # the comparison sees a column that a revision has not added
        metadata = sa.MetaData()
        for table in Base.metadata.sorted_tables:
            table.to_metadata(metadata)
        metadata.tables["attempts"].append_column(sa.Column("added_without_a_revision", sa.JSON, nullable=True))
        assert [d[0] for d in _differences(engine, metadata)] == ["add_column"]
    finally:
        engine.dispose()


def test_a_new_database_is_created_at_the_head_revision(settings_env):
    from storage.db import get_engine

    engine = get_engine()
    assert _revision(engine) == migrate.head_revision()
    assert _differences(engine) == []


def test_a_database_behind_the_code_is_refused_naming_make_migrate_and_both_revisions(settings_env, database_url):
    from storage.db import get_engine

    migrate.upgrade(database_url, "0001")
    with pytest.raises(migrate.SchemaBehind) as refused:
        get_engine()
    message = str(refused.value)
    assert "`make migrate`" in message and "revision 0001" in message
    assert f"revision {migrate.head_revision()}" in message
    migrate.upgrade(database_url)
    get_engine()  # upgraded: opened


def test_a_database_newer_than_the_code_is_refused_naming_both_revisions(settings_env, database_url, tmp_path):
    from storage.db import get_engine, reset_engine

    engine = get_engine()
    with engine.begin() as conn:  # as a later grainlab's upgrade would leave it
        conn.execute(sa.text("UPDATE alembic_version SET version_num = '0099'"))
    reset_engine()
    with pytest.raises(migrate.SchemaAhead) as refused:
        get_engine()
    message = str(refused.value)
    assert "revision 0099" in message and f"revision {migrate.head_revision()}" in message
    assert "newer than this code" in message
    upgrade = _run_migrate(database_url, tmp_path, "upgrade", "head")  # make migrate refuses it too
    assert upgrade.returncode == 1 and "revision 0099" in upgrade.stderr, upgrade.stderr
    assert f"revision {migrate.head_revision()}" in upgrade.stderr


@pytest.mark.parametrize("where", ["behind", "ahead"])
def test_the_api_and_a_worker_refuse_to_start(tmp_path, redis_url, where):
    """Real processes on a SQLite database at another revision exit, their logs naming both revisions."""
    url = f"sqlite:///{tmp_path / 'grainlab.sqlite'}"
    migrate.upgrade(url, "0001" if where == "behind" else "head")
    if where == "ahead":
        engine = make_engine(url)
        with engine.begin() as conn:
            conn.execute(sa.text("UPDATE alembic_version SET version_num = '0099'"))
        engine.dispose()
    stack = Stack(data_dir=tmp_path / "stack", database_url=url)
    stack.data_dir.mkdir()
    try:
        procs = {"api": stack.start_api(), "worker": stack.start_worker()}
        for name, proc in procs.items():
            assert proc.wait(timeout=120) != 0, name
            log = (stack.data_dir / f"{name}.log").read_text()
            assert f"revision {migrate.head_revision()}" in log, log
            assert ("revision 0001" in log and "`make migrate`" in log) if where == "behind" else "revision 0099" in log
    finally:
        stack.stop_all()


def test_processes_starting_at_once_on_an_empty_database_create_it_once(database_url, tmp_path):
    """API and worker processes open a brand-new database together: one creates it, the others wait."""
    env = {**os.environ, "GRAINLAB_DATABASE_URL": database_url, "GRAINLAB_DATA_DIR": str(tmp_path / "var")}
    # each process, its modules loaded, says it is ready and opens the database once all are
    code = textwrap.dedent(f"""\
        import pathlib, sys, time
        from storage.db import get_engine
        (pathlib.Path({str(tmp_path)!r}) / f"ready-{{sys.argv[1]}}").touch()
        while not (pathlib.Path({str(tmp_path)!r}) / "go").exists():
            time.sleep(0.01)
        get_engine()
        """)
    procs = [subprocess.Popen([sys.executable, "-c", code, str(i)], cwd=ROOT, env=env, stderr=subprocess.PIPE,
                              text=True) for i in range(4)]
    try:
        wait_for(lambda: len(list(tmp_path.glob("ready-*"))) == 4, 120, "four processes ready")
    finally:
        (tmp_path / "go").touch()
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
    engine = make_engine(database_url)
    try:
        with engine.connect() as conn:
            assert conn.execute(sa.text("SELECT version_num FROM alembic_version")).scalars().all() == [
                migrate.head_revision()]
        assert _differences(engine) == []
    finally:
        engine.dispose()

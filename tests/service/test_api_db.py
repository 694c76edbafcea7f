"""The dump log's database: Alembic owns the schema; SQLite runs WAL, synchronous=FULL, BEGIN IMMEDIATE."""

from __future__ import annotations

import threading

from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import event, text

from burden.service.db import Base, Database, DumpRecord, alembic_config, head_revision


def database(tmp_path) -> Database:
    db = Database(f"sqlite:///{tmp_path / 'log.db'}", busy_timeout_ms=5000)
    db.upgrade()
    return db


def test_the_migrations_build_exactly_the_tables_the_code_maps(tmp_path):
    db = database(tmp_path)
    with db.engine.connect() as connection:
        assert compare_metadata(MigrationContext.configure(connection), Base.metadata) == []
    assert db.revision() == head_revision()
    db.upgrade()  # idempotent
    assert db.revision() == head_revision()


def test_downgrade_and_upgrade_round_trip(tmp_path):
    db = database(tmp_path)
    config = alembic_config()
    with db.writer.connect() as connection:
        config.attributes["connection"] = connection
        command.downgrade(config, "base")
    assert db.revision() is None
    db.upgrade()
    assert db.revision() == head_revision()


def test_sqlite_runs_in_wal_with_full_sync_and_a_busy_timeout(tmp_path):
    db = database(tmp_path)
    with db.engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert connection.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
        assert connection.exec_driver_sql("PRAGMA busy_timeout").scalar() == 5000


def test_writes_begin_immediate_and_reads_deferred(tmp_path):
    db = database(tmp_path)
    statements = []

    @event.listens_for(db.engine, "before_cursor_execute")
    def record(conn, cursor, statement, *args):
        statements.append(statement)

    with db.write_session() as session, session.begin():
        session.execute(text("SELECT 1"))
    with db.read_session() as session:
        session.execute(text("SELECT 1"))
    assert [s for s in statements if s.startswith("BEGIN")] == ["BEGIN IMMEDIATE", "BEGIN DEFERRED"]


def test_concurrent_writers_never_see_database_is_locked(tmp_path):
    """Eight threads, each its own connection, committing 25 rows each through BEGIN IMMEDIATE."""
    db = database(tmp_path)
    failures = []

    def write(worker: int):
        try:
            for i in range(25):
                with db.write_session() as session, session.begin():
                    session.add(DumpRecord(dump_id=f"w{worker}-{i}", material="ore", stock_line_m=1.5,
                                           batch_mass_kg=1.0, logged_at="t", request_sha256="0" * 64,
                                           request_json="{}", answer_json="{}"))
        except Exception as exc:  # noqa: BLE001 - any failure is what the test looks for
            failures.append(exc)

    threads = [threading.Thread(target=write, args=(w,)) for w in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert failures == []
    with db.read_session() as session:
        assert session.query(DumpRecord).count() == 200

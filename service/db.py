"""The dump log's database: tables, the engine, SQLite's durability settings and sessions.

SQLite (the embedded default) runs in WAL mode with ``synchronous=FULL`` and a busy timeout;
write transactions start with ``BEGIN IMMEDIATE``, so a writer takes the lock before it reads
and can never fail half-way with "database is locked". Any other SQLAlchemy URL (PostgreSQL for
a plant-wide installation) is used as it is. Alembic owns the schema (``service/migrations``).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import ClassVar

from alembic import command
from alembic.config import Config
from alembic.script import ScriptDirectory
from fastapi import Request
from sqlalchemy import (
    Engine,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    create_engine,
    event,
    func,
    inspect,
    select,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, sessionmaker

BEGIN_OPTION = "burden_begin"
REPLAY_BATCH = 500
"""Logged requests read per round trip while the state is rebuilt (memory stays flat)."""


class Base(DeclarativeBase):
    pass


class DumpRecord(Base):
    """One acknowledged dump: the canonical request, the answer given, in log order (``seq``)."""

    __tablename__ = "dumps"
    __table_args__: ClassVar[dict] = {"sqlite_autoincrement": True}

    seq: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    dump_id: Mapped[str] = mapped_column(String(128), unique=True, nullable=False)
    material: Mapped[str] = mapped_column(String(32), nullable=False)
    stock_line_m: Mapped[float] = mapped_column(Float, nullable=False)
    batch_mass_kg: Mapped[float] = mapped_column(Float, nullable=False)
    measured_at: Mapped[str | None] = mapped_column(String(64), nullable=True)
    logged_at: Mapped[str] = mapped_column(String(64), nullable=False)
    request_sha256: Mapped[str] = mapped_column(String(64), nullable=False)
    request_json: Mapped[str] = mapped_column(Text, nullable=False)
    answer_json: Mapped[str] = mapped_column(Text, nullable=False)


class SnapshotRecord(Base):
    """The burden state right after dump ``seq``, for the state fingerprint ``state_key``."""

    __tablename__ = "snapshots"

    seq: Mapped[int] = mapped_column(Integer, ForeignKey("dumps.seq"), primary_key=True)
    state_key: Mapped[str] = mapped_column(String(64), primary_key=True)
    created_at: Mapped[str] = mapped_column(String(64), nullable=False)
    bed_json: Mapped[str] = mapped_column(Text, nullable=False)


def utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="microseconds")


def make_engine(url: str, busy_timeout_ms: int = 30_000) -> Engine:
    """An engine for ``url``; SQLite connections get WAL, ``synchronous=FULL`` and the timeout."""
    if not url.startswith("sqlite"):
        return create_engine(url, pool_pre_ping=True)
    engine = create_engine(url, connect_args={"timeout": busy_timeout_ms / 1000.0})

    @event.listens_for(engine, "connect")
    def _pragmas(dbapi_connection, _record):
        dbapi_connection.isolation_level = None  # the driver's own BEGIN is replaced by ours below
        cursor = dbapi_connection.cursor()
        for pragma in ("journal_mode=WAL", "synchronous=FULL", f"busy_timeout={int(busy_timeout_ms)}",
                       "foreign_keys=ON"):
            cursor.execute(f"PRAGMA {pragma}")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _begin(connection):
        connection.exec_driver_sql(f"BEGIN {connection.get_execution_options().get(BEGIN_OPTION, 'DEFERRED')}")

    return engine


class Database:
    """The engine, a session factory for reads and one for writes (``BEGIN IMMEDIATE`` on SQLite)."""

    def __init__(self, url: str, busy_timeout_ms: int = 30_000):
        self.url = url
        self.engine = make_engine(url, busy_timeout_ms)
        self.writer = self.engine.execution_options(**{BEGIN_OPTION: "IMMEDIATE"})
        self.read_session = sessionmaker(self.engine, expire_on_commit=False)
        self.write_session = sessionmaker(self.writer, expire_on_commit=False)

    def upgrade(self):
        """Bring the schema to the newest Alembic revision (idempotent)."""
        config = alembic_config()
        with self.writer.connect() as connection:
            config.attributes["connection"] = connection
            command.upgrade(config, "head")

    def revision(self) -> str | None:
        """The schema revision the database is at (``None`` before the first migration)."""
        with self.engine.connect() as connection:
            if not inspect(connection).has_table("alembic_version"):
                return None
            return connection.execute(text("SELECT version_num FROM alembic_version")).scalar()

    def ping(self):
        with self.engine.connect() as connection:
            connection.execute(text("SELECT 1"))

    def dispose(self):
        self.engine.dispose()


def alembic_config() -> Config:
    """Alembic's configuration, found inside the installed package."""
    root = Path(str(resources.files("burden.service")))
    config = Config(str(root / "alembic.ini"))
    config.set_main_option("script_location", str(root / "migrations"))
    return config


@lru_cache(maxsize=1)
def head_revision() -> str:
    """The newest revision the code knows."""
    return ScriptDirectory.from_config(alembic_config()).get_current_head()


@dataclass(frozen=True)
class LogExtent:
    """How many dumps the log holds and which is the last."""

    count: int
    last_seq: int
    last_dump_id: str | None


def find_dump(session: Session, dump_id: str) -> DumpRecord | None:
    return session.scalar(select(DumpRecord).where(DumpRecord.dump_id == dump_id))


def log_extent(session: Session) -> LogExtent:
    count = session.scalar(select(func.count()).select_from(DumpRecord)) or 0
    last = session.execute(select(DumpRecord.seq, DumpRecord.dump_id).order_by(DumpRecord.seq.desc()).limit(1)).first()
    return LogExtent(count, last.seq if last else 0, last.dump_id if last else None)


SUMMARY_COLUMNS = (DumpRecord.seq, DumpRecord.dump_id, DumpRecord.material, DumpRecord.stock_line_m,
                   DumpRecord.batch_mass_kg, DumpRecord.measured_at, DumpRecord.logged_at)


def dump_page(session: Session, limit: int, before: int | None) -> tuple[list[dict], int | None]:
    """Up to ``limit`` dump summaries logged before ``seq`` ``before``, newest first, and the
    ``before`` of the next (older) page, None at the end."""
    query = select(*SUMMARY_COLUMNS)
    if before is not None:
        query = query.where(DumpRecord.seq < before)
    rows = session.execute(query.order_by(DumpRecord.seq.desc()).limit(limit + 1)).mappings().all()
    page = [dict(r) for r in rows[:limit]]
    return page, page[-1]["seq"] if len(rows) > limit else None


def latest_snapshot(session: Session, state_key: str, before_seq: int) -> SnapshotRecord | None:
    """The newest snapshot under ``state_key`` taken before dump ``before_seq``."""
    return session.scalar(select(SnapshotRecord).where(SnapshotRecord.state_key == state_key,
                                                       SnapshotRecord.seq < before_seq)
                          .order_by(SnapshotRecord.seq.desc()).limit(1))


def logged_requests(session: Session, after_seq: int, before_seq: int):
    """``(seq, request_json)`` of the dumps logged between the two, in log order, streamed."""
    return session.execute(select(DumpRecord.seq, DumpRecord.request_json)
                           .where(DumpRecord.seq > after_seq, DumpRecord.seq < before_seq)
                           .order_by(DumpRecord.seq).execution_options(yield_per=REPLAY_BATCH))


def read_session(request: Request) -> Iterator[Session]:
    """FastAPI dependency: a read-only session of the app's database."""
    with request.app.state.db.read_session() as session:
        yield session

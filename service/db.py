"""The dump log's database: tables, the engine, SQLite's durability settings and sessions.

SQLite (the embedded default) runs in WAL mode with ``synchronous=FULL`` and a busy timeout;
write transactions start with ``BEGIN IMMEDIATE``, so a writer takes the lock before it reads
and can never fail half-way with "database is locked". Any other SQLAlchemy URL (PostgreSQL for
a plant-wide installation) is used as it is. Alembic owns the schema (``service/migrations``).

:func:`open_log` is how the service opens its log: one process per SQLite file (an OS file lock
beside it), the file checked (``PRAGMA quick_check``, a burden schema) and migrated. Every
database error that is a fault of the storage rather than of the code (an I/O error, a full
disk, a damaged file, a lock held too long) is raised as a
:class:`~burden.service.errors.ServiceFault` and remembered in :class:`StorageHealth` for
``/readyz``.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import sqlite3
import struct
import threading
from collections.abc import Iterator
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import IO, ClassVar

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
    delete,
    event,
    func,
    inspect,
    select,
    text,
)
from sqlalchemy.engine import ExceptionContext, make_url
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, sessionmaker

from .config import DB_SETTING
from .errors import LogBusy, LogCorrupt, LogRefused, ServiceFault, StorageFault
from .paths import FIXES, denied, file_problem, no_file, no_room, not_writable, read_only, unreachable

BEGIN_OPTION = "burden_begin"
REPLAY_BATCH = 500
"""Logged requests read per round trip while the state is rebuilt (memory stays flat)."""
LARGEST_SEQ = 2**63 - 1
"""SQLite's largest integer, so the largest ``seq`` a query can name."""
FAULT_OF_CODE = {
    sqlite3.SQLITE_IOERR: StorageFault, sqlite3.SQLITE_FULL: StorageFault, sqlite3.SQLITE_CANTOPEN: StorageFault,
    sqlite3.SQLITE_READONLY: StorageFault, sqlite3.SQLITE_PROTOCOL: StorageFault,
    sqlite3.SQLITE_CORRUPT: LogCorrupt, sqlite3.SQLITE_NOTADB: LogCorrupt,
    sqlite3.SQLITE_BUSY: LogBusy, sqlite3.SQLITE_LOCKED: LogBusy,
}
"""The fault each SQLite primary result code is (other codes are errors of the code, answered 500)."""
FAULT_OF_MESSAGE = (
    ("disk I/O error", StorageFault), ("database or disk is full", StorageFault),
    ("unable to open database file", StorageFault), ("readonly database", StorageFault),
    ("malformed", LogCorrupt), ("file is not a database", LogCorrupt), ("Could not decode to UTF-8", LogCorrupt),
    ("database is locked", LogBusy),
)
"""The same by message, for the errors Python's sqlite3 module raises without a result code."""
QUICK_CHECK_LISTED = 3
LITTLE_ROOM_BYTES = 1 << 20
"""Less room than this left where the log is, when its storage fails at start, is named as the likely reason."""
WAL_HEADER = struct.Struct(">8I")
"""A write-ahead log's header: magic, version, page size, checkpoint, two salts, two checksums."""
WAL_MAGIC = {0x377F0682: "<", 0x377F0683: ">"}
"""The magic numbers, and the byte order of the words their checksums sum."""
WAL_VERSION = 3007000
FIRST_TABLES = ("dumps", "snapshots")
"""The tables of the first revision: a log at any revision of burden's holds them."""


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


class VoidRecord(Base):
    """A dump declared void: it stays in the log, and the burden state is the log without it.

    Appended only, as the dumps are; at most one per dump.
    """

    __tablename__ = "voids"

    dump_seq: Mapped[int] = mapped_column(Integer, ForeignKey("dumps.seq"), primary_key=True)
    reason: Mapped[str] = mapped_column(Text, nullable=False)
    voided_at: Mapped[str] = mapped_column(String(64), nullable=False)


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


def fault_of(error: BaseException | None) -> type[ServiceFault] | None:
    """The fault a DBAPI error is, or ``None`` for an error of the code (a missing table, a constraint)."""
    if not isinstance(error, sqlite3.Error):
        return None
    code = getattr(error, "sqlite_errorcode", None)
    if code is not None:
        return FAULT_OF_CODE.get(code & 0xFF)
    return next((kind for words, kind in FAULT_OF_MESSAGE if words in str(error)), None)


FAULT_REASONS = {
    StorageFault: "the storage of the dump log failed: {}; check the disk that holds the database",
    LogCorrupt: "the dump log's file is damaged: {}; restore it from a backup and restart the service",
    LogBusy: "another program has held the database's write lock longer than the busy timeout: {}",
}
"""What each fault says, for an answer and for a refusal at start; ``{}`` is the database's error."""


@dataclass(frozen=True)
class Fault:
    """A storage fault: its kind, the database's latest error and when the fault began (UTC, ISO 8601)."""

    kind: type[ServiceFault]
    error: str
    since: str


class StorageHealth:
    """The fault the database is in, for ``/readyz``: noted by any operation that meets one.

    A storage fault lasts until a dump's write commits again; a damaged file until the process ends
    (start-up refuses it). A lock held by another program is answered but is no fault.
    """

    def __init__(self):
        self.fault: Fault | None = None
        self._lock = threading.Lock()

    def note(self, kind: type[ServiceFault], error: str) -> Fault:
        with self._lock:
            current = self.fault
            if current is not None and current.kind is LogCorrupt:
                return current
            if current is not None and current.kind is kind:
                self.fault = replace(current, error=error)
            else:
                self.fault = Fault(kind, error, utc_now())
            return self.fault

    def dump_committed(self):
        """A dump's write committed, so the storage takes a dump's pages again and a storage fault is
        over. A void's or a snapshot's write is no such evidence: a void writes one page, a dump
        several, and a disk with room for one page may have none for the others."""
        with self._lock:
            if self.fault is not None and self.fault.kind is StorageFault:
                self.fault = None

    def refuse_if_corrupt(self):
        fault = self.fault
        if fault is not None and fault.kind is LogCorrupt:
            raise LogCorrupt("database", FAULT_REASONS[LogCorrupt].format(fault.error), fault.since)


class Database:
    """The engine, a session factory for reads and one for writes (``BEGIN IMMEDIATE`` on SQLite).

    ``lock`` and ``files`` (from :func:`open_log`) are released by :meth:`dispose`.
    """

    def __init__(self, url: str, busy_timeout_ms: int = 30_000, lock: LogLock | None = None):
        self.url = url
        self.files: LogFiles | None = None
        self.engine = make_engine(url, busy_timeout_ms)
        self.writer = self.engine.execution_options(**{BEGIN_OPTION: "IMMEDIATE"})
        self.read_session = sessionmaker(self.engine, expire_on_commit=False)
        self.write_session = sessionmaker(self.writer, expire_on_commit=False)
        self.health = StorageHealth()
        self.lock = lock
        event.listen(self.engine, "handle_error", self._raise_fault)

    @property
    def name(self) -> str:
        return log_name(self.url)

    def _raise_fault(self, context: ExceptionContext):
        """Raise a storage fault as the :class:`ServiceFault` it is; leave other errors alone."""
        kind = fault_of(context.original_exception) or (StorageFault if context.is_disconnect else None)
        if kind is None:
            return
        error = str(context.original_exception)
        since = None
        if kind is not LogBusy:
            context.is_disconnect = True  # the pool's connections are replaced: none is reused after a fault
            since = self.health.note(kind, error).since
        raise kind("database", FAULT_REASONS[kind].format(error), since)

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

    def logged_json(self, text: str, dump_id: str):
        """A JSON column of a logged dump: text that does not parse means the file is damaged
        (the log only ever holds JSON it wrote), a fault like any other damage."""
        try:
            return json.loads(text)
        except ValueError as exc:
            fault = self.health.note(LogCorrupt, f"dump {dump_id!r} does not parse ({exc})")
            raise LogCorrupt("dump_id", FAULT_REASONS[LogCorrupt].format(fault.error), fault.since) from None

    def quick_check(self) -> list[str]:
        """``PRAGMA quick_check``'s findings (SQLite): empty when the file is sound."""
        with self.engine.connect() as connection:
            found = [row[0] for row in connection.exec_driver_sql("PRAGMA quick_check")]
        return [] if found == ["ok"] else found

    def missing_bytes(self, path: Path) -> int:
        """How much shorter the SQLite file is than its pages once the write-ahead log is copied into
        it: 0 when it is whole, or when a reader kept the copy from finishing."""
        with self.engine.connect() as connection:
            busy, _, _ = connection.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)").one()
            pages = connection.exec_driver_sql("PRAGMA page_count").scalar()
            page_size = connection.exec_driver_sql("PRAGMA page_size").scalar()
        return 0 if busy else max(0, pages * page_size - path.stat().st_size)

    def files_problem(self) -> str | None:
        """What is wrong with the SQLite file, its write-ahead log and its wal-index now (:meth:`LogFiles.problem`)."""
        return self.files.problem() if self.files is not None else None

    def check_files(self):
        """Raise a storage fault when the SQLite file, its write-ahead log or its wal-index is no longer
        the one opened, or the log's header is damaged: the dumps written then could be lost."""
        problem = self.files_problem()
        if problem is not None:
            fault = self.health.note(StorageFault, problem)
            raise StorageFault("database", FAULT_REASONS[StorageFault].format(problem), fault.since)

    def dispose(self):
        self.engine.dispose()
        if self.files is not None:
            self.files.close()
        if self.lock is not None:
            self.lock.release()


LOCK_SUFFIX = ".lock"


class LogLock:
    """An exclusive ``flock`` on ``<database>.lock`` beside a SQLite file, for the process's life.

    One ``burden serve`` per dump log: a second one is refused at start. The operating system
    releases the lock when the holder ends in any way (``kill -9``, a crash, a power cut), so a
    standby that starts after that takes the log over. The file names its holder (after a stop,
    the last one: it stays, docs/service.md, 'One process per log').
    """

    def __init__(self, database: Path):
        self.database, self.path = database, database.with_name(database.name + LOCK_SUFFIX)
        self._file: IO[str] | None = None

    def hold(self):
        """Take the lock, or raise :class:`LogRefused`: for the database when another process holds it,
        else for the lock file's path (:func:`path_refused`)."""
        named = f"the lock file {self.path}"
        found = file_status(self.path)
        problem = None if isinstance(found, OSError) else no_file(named, found)
        if problem is not None:  # open() says "not seekable" of a named pipe, "Is a directory" of a folder
            raise path_refused(f"{problem}; remove it, and burden serve makes the file again")
        try:
            file = open(self.path, "a+")  # noqa: SIM115 - held open for the process's life
        except OSError as exc:
            raise path_refused(self.open_problem(named, exc)) from None
        try:
            fcntl.flock(file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            file.seek(0)
            holder = file.read().strip() or "a process"
            file.close()
            raise LogRefused(str(self.database), f"the dump log is held by another burden serve ({holder}, as its "
                             f"lock file {self.path.name} says); one process serves a log: stop that one, or run "
                             "this one as a standby that starts when the lock is free (docs/service.md, 'One "
                             "process per log')") from None
        except OSError as exc:  # ENOLCK, EINVAL: a file system without flock
            file.close()
            raise path_refused(f"{named} cannot be locked ({exc.strerror}): keep the log on a file system with "
                               "flock, such as a local disk") from None
        try:
            file.truncate(0)
            # unbuffered: a buffered line that did not fit would raise again when the file is closed
            os.write(file.fileno(), f"pid {os.getpid()} on {socket.gethostname()} since {utc_now()}\n".encode())
        except OSError as exc:
            file.close()
            raise path_refused(self.write_problem(named, exc)) from None
        self._file = file

    @staticmethod
    def write_problem(named: str, error: OSError) -> str:
        """Why the lock file (``named``) could not be written, and what to do."""
        if error.errno == errno.ENOSPC:
            return no_room(named, "written")
        return f"{named} cannot be written ({error.strerror}); check the disk that holds it"

    def open_problem(self, named: str, error: OSError) -> str:
        """Why the lock file (``named``) could not be opened, and what to do."""
        if error.errno == errno.ENAMETOOLONG:
            return (f"{named} cannot be opened ({error.strerror}): its name is the database's and {LOCK_SUFFIX}, so "
                    f"the database's name must be {len(LOCK_SUFFIX)} bytes shorter than the file system allows (250 "
                    "bytes on most); give a shorter one")
        done = "opened" if os.path.lexists(self.path) else "made"
        if error.errno == errno.EROFS:
            return read_only(named, done)
        if error.errno == errno.ENOSPC:  # no inode left
            return no_room(named, done)
        if error.errno == errno.EACCES:
            return denied(named, done, "write it" if done == "opened" else "make files in its folder", "folder")
        if error.errno in FIXES:  # a lookup that failed: a loop of links
            return unreachable(named, error)
        return f"{named} cannot be opened ({error.strerror or error})"

    def release(self):
        if self._file is not None:
            self._file.close()  # closing the descriptor releases the flock
            self._file = None


DUMPS_LOST = "the dumps written since would be lost"
LOCKS_UNSEEN = ("a program that opens the log now builds a wal-index of its own and does not see this service's "
                "locks, so a write of its could overwrite the dumps written since; restart the service, which "
                "builds the wal-index afresh")
REPLACED_MEANS = (DUMPS_LOST, DUMPS_LOST, LOCKS_UNSEEN)
"""What each file of a log (:func:`log_paths`) removed or replaced while the service runs means."""
SECOND_NAME_MEANS = (
    "a program that opens the log by another name keeps a write-ahead log of its own",
    ("a program that opens a database by a name whose write-ahead log this file is (<that name>-wal) takes this "
     "log's write-ahead log for its own and writes into it"),
    ("a program that opens a database by a name whose wal-index this file is (<that name>-shm) takes this log's "
     "wal-index for its own and writes into it"),
)
"""What a second name (a hard link) of each file of a log (:func:`log_paths`) lets another program do."""


class LogFiles:
    """A SQLite file, its write-ahead log and its wal-index as they were once the log was opened, kept
    open by an idle connection of its own, so that SQLite never deletes and recreates the write-ahead
    log and the wal-index while the service runs (it does when its last connection closes)."""

    def __init__(self, database: Path):
        self.paths = log_paths(database)
        self._keeper = sqlite3.connect(database, check_same_thread=False)
        self._keeper.execute("SELECT count(*) FROM sqlite_master").fetchall()  # opens the -wal and the -shm
        self.identities = [file_identity(file_status(path)) for path in self.paths]

    def problem(self) -> str | None:
        """What is wrong with the files now: one removed, replaced or given a second name, or a
        damaged log header."""
        for path, identity, meaning, named in zip(self.paths, self.identities, REPLACED_MEANS, SECOND_NAME_MEANS,
                                                  strict=True):
            found = file_status(path)
            if file_identity(found) != identity:
                return f"{path} {how_changed(found)} while the service ran, so {meaning}"
            problem = links_problem(path, found, named)
            if problem is not None:
                return problem
        return wal_problem(self.paths[1])

    def close(self):
        self._keeper.close()


def file_status(path: Path) -> os.stat_result | OSError:
    """``path``'s status, or the error met when there is no file there to see: removed, or a folder
    on the way moved away or replaced (by a file: not a directory; by a loop of symbolic links), or
    out of reach."""
    try:
        return path.stat()
    except OSError as exc:
        return exc


def file_identity(found: os.stat_result | OSError) -> tuple[int, int] | None:
    return None if isinstance(found, OSError) else (found.st_dev, found.st_ino)


def how_changed(found: os.stat_result | OSError) -> str:
    """How a file of the log is no longer the one opened: gone from its path or another file there,
    or, for any other error, the operating system's reason."""
    if isinstance(found, OSError) and found.errno != errno.ENOENT:
        return f"could not be reached ({found.strerror})"
    return "was removed or replaced"


def links_problem(path: Path, found: os.stat_result | OSError, means: str) -> str | None:
    """What is wrong with a file of the log that has more than one name (hard links), which SQLite
    does not support: it names a database's write-ahead log and wal-index after the name it was
    opened by, and the lock beside one name does not keep a ``burden serve`` on another off the log.
    ``means`` is what the second name of this file lets another program do (:data:`SECOND_NAME_MEANS`)."""
    if isinstance(found, OSError) or found.st_nlink < 2:
        return None
    return (f"{path} has {found.st_nlink} names (hard links), which SQLite does not support: {means}, and a "
            "burden serve on that name takes no lock this one holds, so dumps could be lost or the file damaged; "
            "remove the other names (find <its file system's mount point> -samefile <that path> lists them), and "
            "copy a log rather than link it")


def opening_problem(database: Path) -> str | None:
    """What refuses a SQLite file before it is read: it, its write-ahead log or its wal-index is a
    symbolic link (SQLite follows none to those two), cannot be looked up (a loop of symbolic
    links: SQLite could not open it, said as a failing disk), is no file (a folder, a named pipe:
    SQLite would wait on a pipe, or say a disk fails; a folder's links were taken for a second
    name), has a second name, or may not be read and written by this user or on a read-only file
    system, its folder may not be written where one of them is still to be made (SQLite said
    "unable to open database file" for both), or the write-ahead log's header is damaged."""
    to_make = False
    for path, means in zip(log_paths(database), SECOND_NAME_MEANS, strict=True):
        found = file_status(path)
        if isinstance(found, OSError) and found.errno != errno.ENOENT:
            return unreachable(str(path), found)
        if os.path.islink(path):  # SQLite said "unable to open database file"
            return (f"{path} is a symbolic link (to {os.readlink(path)}), which SQLite does not follow where it "
                    "keeps a file of the log; move the file it leads to in its place, or remove the link if it "
                    "leads to none")
        if isinstance(found, OSError):
            to_make = True
            continue
        problem = no_file(str(path), found)
        if problem is not None:
            return f"{problem}, where SQLite keeps a file of the log; move it away"
        problem = links_problem(path, found, means)
        if problem is not None:
            return problem
        if not os.access(path, os.R_OK | os.W_OK):
            return not_writable(path, str(path), "opened", "read and write it")
    if to_make and not os.access(database.parent, os.W_OK):
        return not_writable(database.parent, f"the folder {database.parent}", "written", "make files in it, where "
                            "SQLite keeps the log's files", "folder")
    problem = wal_problem(wal_path(database))
    if problem is not None:
        return f"{problem}: restore the log from a backup, or move it away to serve what the database file alone holds"
    return None


def wal_path(database: Path) -> Path:
    return database.with_name(database.name + "-wal")


def log_paths(database: Path) -> tuple[Path, Path, Path]:
    """A SQLite file's files in WAL mode: itself, its write-ahead log and its wal-index (``-shm``),
    where the programs on the log see each other's locks."""
    return database, wal_path(database), database.with_name(database.name + "-shm")


def wal_problem(wal: Path) -> str | None:
    """What is wrong with a write-ahead log's header; ``None`` if it is sound or no frame was written.

    SQLite ignores a log whose header is damaged, and with it every transaction the log holds."""
    try:
        with open(wal, "rb") as file:
            header = file.read(WAL_HEADER.size)
    except OSError:  # none yet, or one that SQLite cannot open either and refuses as a storage fault
        return None
    if len(header) < WAL_HEADER.size:
        return None
    magic, version, *_, first, second = WAL_HEADER.unpack(header)
    order = WAL_MAGIC.get(magic)
    if order is None or version != WAL_VERSION or wal_checksum(header[:24], order) != (first, second):
        return (f"the header of the write-ahead log {wal} is damaged, so SQLite would ignore the log and the dumps "
                "it holds")
    return None


def wal_checksum(data: bytes, order: str) -> tuple[int, int]:
    """SQLite's checksum of a write-ahead log's header: running sums of its 32-bit words, in pairs."""
    s1 = s2 = 0
    words = struct.unpack(f"{order}{len(data) // 4}I", data)
    for x0, x1 in zip(words[::2], words[1::2], strict=True):
        s1 = (s1 + x0 + s2) & 0xFFFFFFFF
        s2 = (s2 + x1 + s1) & 0xFFFFFFFF
    return s1, s2


def sqlite_file(url: str) -> Path | None:
    """The file of a SQLite URL (``None`` for another database or an in-memory one), its symbolic
    links resolved as SQLite resolves them, so that the lock and the checks are those of the file
    SQLite opens, not of a link to it. A path that cannot be looked up (a loop of links, a name too
    long) is resolved as far as it can be, never an error: :func:`open_log` refuses it with the
    reason (``Path.resolve`` raised RuntimeError on a loop, a traceback from ``burden serve``)."""
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite" or parsed.database in (None, "", ":memory:"):
        return None
    return Path(os.path.realpath(parsed.database))


def redacted(url: str) -> str:
    """A database URL without its password."""
    return make_url(url).render_as_string(hide_password=True)


def log_name(url: str) -> str:
    """How messages name a log: its SQLite file, or its URL without the password."""
    path = sqlite_file(url)
    return str(path) if path else redacted(url)


def open_log(url: str, busy_timeout_ms: int = 30_000) -> Database:
    """The dump log at ``url`` held, checked and migrated to the code's head revision.

    Raises :class:`LogRefused` and why. For ``--db`` (:func:`path_refused`), the path in the reason:
    its folder is missing or a file, the path cannot be looked up (a loop of symbolic links, a name
    too long: :func:`~burden.service.paths.file_problem`), the lock file cannot be used
    (:meth:`LogLock.hold`), the file, its write-ahead log or its wal-index is no file, has a second
    name (the lock beside one name would not hold a process on another) or may not be read and
    written (:func:`opening_problem`). For the file (or the URL without its password): another
    process holds the log, the file is damaged or is no burden log, its schema is one this version
    does not know, or the storage fails.
    """
    path, name, lock = sqlite_file(url), log_name(url), None
    if path is not None:
        problem = file_problem(path, stored=True)  # a missing folder, a loop of links, a device, a named pipe...
        if problem is not None:
            raise path_refused(problem)
        lock = LogLock(path)
        lock.hold()
        problem = opening_problem(path)
        if problem is not None:
            lock.release()
            raise path_refused(problem)
    db = Database(url, busy_timeout_ms, lock)
    try:
        if path is not None:
            _check_sqlite_file(db, path, name)
        _check_schema(db, name)
        db.upgrade()
        if path is not None:
            db.files = LogFiles(path)
    except ServiceFault as exc:
        db.dispose()
        hint = little_room(path) if isinstance(exc, StorageFault) else ""  # not for a damaged or busy log
        raise LogRefused(name, exc.reason + hint) from None
    except LogRefused:
        db.dispose()
        raise
    return db


def little_room(database: Path | None) -> str:
    """``"; the file system that holds it has only <n> bytes left ..."`` where the SQLite file's has
    less than :data:`LITTLE_ROOM_BYTES` or no inode left (SQLite says "disk I/O error" of a wal-index
    it cannot grow, and "database or disk is full" without naming the disk); else nothing."""
    try:
        found = os.statvfs(database.parent) if database is not None else None
    except OSError:
        found = None
    if found is None:
        return ""
    room = found.f_bavail * found.f_frsize
    if room < LITTLE_ROOM_BYTES:
        left = f"only {room:,} bytes" if room else "no room"
    elif found.f_files and not found.f_favail:  # f_files 0: a file system that counts no inodes
        left = "no inode"
    else:
        return ""
    return (f"; the file system that holds it has {left} left, which is likely why: make room on it, or choose "
            f"another folder ({DB_SETTING})")


def path_refused(problem: str) -> LogRefused:
    """The log refused for a path that ``problem`` names (the log's, its folder's, a file's beside it):
    as ``--db``, the setting the path comes from, so that the path is named once."""
    return LogRefused("--db", f"{problem} ({DB_SETTING})")


def _check_sqlite_file(db: Database, path: Path, name: str):
    try:
        problems = db.quick_check()
        missing = db.missing_bytes(path)
    except LogCorrupt as exc:
        raise LogRefused(name, exc.reason) from None
    if problems:
        listed = "; ".join(problems[:QUICK_CHECK_LISTED])
        more = f" and {len(problems) - QUICK_CHECK_LISTED} more" if len(problems) > QUICK_CHECK_LISTED else ""
        raise LogRefused(name, f"the file is damaged: PRAGMA quick_check found {listed}{more}; restore the log "
                               "from a backup")
    if missing:
        raise LogRefused(name, f"the file is damaged: it is {missing} bytes shorter than its pages (truncated, as "
                               "by a copy cut short); restore the log from a backup")


def _check_schema(db: Database, name: str):
    with db.engine.connect() as connection:
        tables = sorted(inspect(connection).get_table_names())
    revision = db.revision()
    if tables and revision is None:
        raise LogRefused(name, f"is not a burden dump log: it holds the tables {', '.join(tables)} and no "
                               "schema revision (alembic_version)")
    known = {script.revision for script in ScriptDirectory.from_config(alembic_config()).walk_revisions()}
    if revision is not None and revision not in known:
        raise LogRefused(name, f"its schema is at revision {revision!r}, which this version of burden does not "
                               f"know (it knows {', '.join(sorted(known))}): a newer version, or another program, "
                               "wrote it")
    missing = [table for table in FIRST_TABLES if table not in tables]
    if revision is not None and missing:
        raise LogRefused(name, f"is not a burden dump log: it is at revision {revision!r} but holds no table "
                               f"{', '.join(missing)} (it holds {', '.join(tables)}): another program's schema "
                               "has a revision of that name")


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
    """How many dumps the log holds, how many of them are void, which is the last, and which is
    the last one charged (not void)."""

    count: int
    voided: int
    last_seq: int
    last_charged: DumpRecord | None


def find_dump(session: Session, dump_id: str) -> DumpRecord | None:
    return session.scalar(select(DumpRecord).where(DumpRecord.dump_id == dump_id))


def find_dump_and_void(session: Session, dump_id: str) -> tuple[DumpRecord | None, VoidRecord | None]:
    """Dump ``dump_id`` and its void record, in one query: ``(None, None)`` when the log has no such
    dump, ``(dump, None)`` when it is not void."""
    found = session.execute(select(DumpRecord, VoidRecord).outerjoin(VoidRecord, VoidRecord.dump_seq == DumpRecord.seq)
                            .where(DumpRecord.dump_id == dump_id)).first()
    return (None, None) if found is None else tuple(found)


_NOT_VOID = ~select(VoidRecord.dump_seq).where(VoidRecord.dump_seq == DumpRecord.seq).exists()


def log_extent(session: Session) -> LogExtent:
    count = session.scalar(select(func.count()).select_from(DumpRecord)) or 0
    voided = session.scalar(select(func.count()).select_from(VoidRecord)) or 0
    last_seq = session.scalar(select(func.max(DumpRecord.seq))) or 0
    last_charged = session.scalar(select(DumpRecord).where(_NOT_VOID).order_by(DumpRecord.seq.desc()).limit(1))
    return LogExtent(count, voided, last_seq, last_charged)


SUMMARY_COLUMNS = (DumpRecord.seq, DumpRecord.dump_id, DumpRecord.material, DumpRecord.stock_line_m,
                   DumpRecord.batch_mass_kg, DumpRecord.measured_at, DumpRecord.logged_at)


def dump_page(session: Session, limit: int, before: int | None) -> tuple[list[dict], int | None]:
    """Up to ``limit`` dump summaries logged before ``seq`` ``before``, newest first, each saying
    whether it is void, and the ``before`` of the next (older) page, None at the end."""
    query = select(*SUMMARY_COLUMNS, (~_NOT_VOID).label("voided"))
    if before is not None:
        query = query.where(DumpRecord.seq < before)
    rows = session.execute(query.order_by(DumpRecord.seq.desc()).limit(limit + 1)).mappings().all()
    page = [dict(r) for r in rows[:limit]]
    return page, page[-1]["seq"] if len(rows) > limit else None


def snapshots_before(session: Session, state_key: str, before_seq: int) -> Iterator[SnapshotRecord]:
    """The snapshots under ``state_key`` taken before dump ``before_seq``, newest first, streamed."""
    return session.scalars(select(SnapshotRecord).where(SnapshotRecord.state_key == state_key,
                                                        SnapshotRecord.seq < before_seq)
                           .order_by(SnapshotRecord.seq.desc()).execution_options(yield_per=1))


def logged_requests(session: Session, after_seq: int, before_seq: int):
    """``(seq, request_json)`` of the dumps logged between the two and not void, in log order, streamed."""
    return session.execute(select(DumpRecord.seq, DumpRecord.request_json)
                           .where(DumpRecord.seq > after_seq, DumpRecord.seq < before_seq, _NOT_VOID)
                           .order_by(DumpRecord.seq).execution_options(yield_per=REPLAY_BATCH))


def add_void(session: Session, seq: int, reason: str) -> VoidRecord:
    """Void dump ``seq`` and drop the snapshots it makes stale (those taken at or after it: a
    snapshot is a cache of the state, not part of the log)."""
    void = VoidRecord(dump_seq=seq, reason=reason, voided_at=utc_now())
    session.add(void)
    session.execute(delete(SnapshotRecord).where(SnapshotRecord.seq >= seq))
    return void


def read_session(request: Request) -> Iterator[Session]:
    """FastAPI dependency: a read-only session of the app's database."""
    with request.app.state.db.read_session() as session:
        yield session

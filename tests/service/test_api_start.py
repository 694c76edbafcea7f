"""Start-up against real ``burden serve`` processes: one process per dump log, and every log or
setting it cannot use refused with ``error: <what>: <why>`` and exit status 2, never a traceback."""

from __future__ import annotations

import errno
import fnmatch
import os
import socket
import sqlite3
import subprocess
from pathlib import Path

import httpx
import pytest

from burden.service.bench.server import Server, burden_command, environment, running_server
from burden.service.config import Settings
from burden.service.db import Database
from burden.service.errors import LogRefused, StorageFault
from tests.service.api_bodies import charge_bodies
from tests.service.conftest import make_client

START_TIMEOUT_S = 60


def serve(db, **settings) -> subprocess.CompletedProcess:
    """``burden serve`` that is expected to refuse to start (it would listen on port 1 otherwise)."""
    return subprocess.run(burden_command() + ["serve", "--port", "1", "--db", str(db)], env=environment(settings),
                          capture_output=True, text=True, timeout=START_TIMEOUT_S, check=False)


def assert_refused(done: subprocess.CompletedProcess, *words: str) -> str:
    """The ``error: `` line of a refusal (exit status 2, no traceback) that holds every one of ``words``."""
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and "Traceback" not in done.stdout, done.stderr
    error = [line for line in done.stderr.splitlines() if line.startswith("error: ")]
    assert error, done.stderr
    for word in words:
        assert word in error[0], error[0]
    return error[0]


def assert_path_refused(done: subprocess.CompletedProcess, path, *words: str):
    """A refusal of the log's path (or of a file beside it) for ``--db``, naming ``path`` once."""
    error = assert_refused(done, "error: --db: ", *words, "(--db or BURDEN_DB)")
    assert error.count(str(path)) == 1, error


def test_a_second_server_on_a_held_log_is_refused_and_a_standby_takes_over_after_a_kill_9(tmp_path):
    with running_server(tmp_path, snapshot_every=4) as first:
        for body in charge_bodies("own", 3):
            assert httpx.post(f"{first.url}/v1/dumps", json=body, timeout=30).status_code == 201
        error = assert_refused(serve(first.db_path), f"error: {first.db_path}: ", "held by another burden serve",
                               f"pid {first.process.pid}", "as its lock file burden.db.lock says")
        assert error.count(str(first.db_path)) == 1, error
        first.kill9()  # the OS releases the lock of a killed process
        standby = Server(db_path=first.db_path, log_path=tmp_path / "standby.log").start()
        try:
            state = httpx.get(f"{standby.url}/v1/state").json()
            assert (state["dumps_logged"], state["last_dump_id"]) == (6, "own-2-ore")
        finally:
            standby.stop()


def test_a_hard_link_to_a_live_log_starts_no_second_server(tmp_path):
    """The lock sits beside a name: a burden serve on another name of the same file would take no
    lock the first holds, and SQLite would give it a write-ahead log of its own."""
    with running_server(tmp_path) as first:
        assert httpx.post(f"{first.url}/v1/dumps", json=charge_bodies("own", 1)[0], timeout=30).status_code == 201
        other = tmp_path / "other.db"
        os.link(first.db_path, other)
        assert_path_refused(serve(other), other, f"{other} has 2 names (hard links)", "opens the log by another "
                            "name keeps a write-ahead log of its own", "remove the other names",
                            "-samefile <that path> lists them")
    assert_refused(serve(first.db_path), "has 2 names")  # nor does the first start again while the link is there
    other.unlink()
    first.start()
    first.stop()


def test_a_symbolic_link_to_a_live_log_is_the_log_itself(tmp_path):
    """SQLite follows a link to the file it names, and so does the lock: a database URL through a
    link to a served log once took a lock beside the link and started a second writer."""
    with running_server(tmp_path) as first:
        (tmp_path / "link.db").symlink_to("burden.db")
        assert_refused(serve(f"sqlite:///{tmp_path / 'link.db'}"), str(first.db_path), "held by another burden serve")


@pytest.mark.parametrize("linked, means", [
    ("burden.db-wal", ("a program that opens a database by a name whose write-ahead log this file is (<that "
                       "name>-wal) takes this log's write-ahead log for its own")),
    ("burden.db-shm", ("a program that opens a database by a name whose wal-index this file is (<that name>-shm) "
                       "takes this log's wal-index for its own")),
])
def test_a_write_ahead_log_or_wal_index_with_a_second_name_is_refused(tmp_path, linked, means):
    """Said of a -wal or a -shm, "a program that opens the log by another name keeps a write-ahead
    log of its own" was about the database file, not the file with the second name."""
    with running_server(tmp_path) as server:
        assert httpx.post(f"{server.url}/v1/dumps", json=charge_bodies("own", 1)[0], timeout=30).status_code == 201
        server.kill9()  # the write-ahead log and the wal-index stay, with the dump in the first
    os.link(tmp_path / linked, tmp_path / "saved")
    done = serve(server.db_path)
    assert_path_refused(done, tmp_path / linked, f"{tmp_path / linked} has 2 names", means, "remove the other names")
    assert "by another name keeps a write-ahead log of its own" not in done.stderr


def test_two_apps_in_one_process_cannot_hold_one_log(tmp_path):
    settings = Settings(db=str(tmp_path / "held.db"))
    with make_client(settings), pytest.raises(LogRefused, match="held by another burden serve"), \
            make_client(settings):
        pass
    with make_client(settings) as again:  # released when the first app stopped
        assert again.get("/readyz").status_code == 200


def test_a_file_system_without_flock_refuses_the_log_naming_the_lock_file(tmp_path, monkeypatch):
    """Some network file systems answer flock with ENOLCK; none is at hand here, so flock is made to."""
    import errno
    import fcntl

    def no_locks(file, operation):
        raise OSError(errno.ENOLCK, os.strerror(errno.ENOLCK))

    monkeypatch.setattr(fcntl, "flock", no_locks)
    with pytest.raises(LogRefused) as refused, make_client(Settings(db=str(tmp_path / "burden.db"))):
        pass
    assert refused.value.what == "--db"
    assert f"the lock file {tmp_path / 'burden.db.lock'} cannot be locked (No locks available)" in refused.value.why
    assert "local disk" in refused.value.why


def test_a_storage_fault_at_start_is_refused_naming_the_log_and_releases_it(tmp_path, monkeypatch):
    """What a failing disk does while the log is migrated; no real fault is left at start that the
    checks before it do not refuse by its path (a folder as the -wal was one)."""
    reason = "the storage of the dump log failed: disk I/O error; check the disk"

    def failing(db):
        raise StorageFault("database", reason)

    monkeypatch.setattr(Database, "upgrade", failing)
    settings = Settings(db=str(tmp_path / "burden.db"))
    with pytest.raises(LogRefused) as refused, make_client(settings):
        pass
    assert (refused.value.what, refused.value.why) == (str(tmp_path / "burden.db"), reason)
    monkeypatch.undo()
    with make_client(settings) as again:  # the lock was released with the refusal
        assert again.get("/readyz").status_code == 200


def corrupt(path, offset: int = 8192, size: int = 16384):
    """Garbage over part of a SQLite file, as a failing disk or a stray write leaves it."""
    with open(path, "r+b") as file:
        file.seek(offset)
        file.write(bytes(range(256)) * (size // 256))


def damage_wal_header(database):
    """Garbage over the header of a log's write-ahead log, so that SQLite would ignore the log."""
    with open(database.with_name(database.name + "-wal"), "r+b") as file:
        file.write(bytes(range(32)))


def logged(path, charges: int = 0):
    """A dump log at ``path`` with ``charges`` coke-and-ore pairs, written by an in-process app."""
    with make_client(Settings(db=str(path))) as client:
        for body in charge_bodies("log", charges):
            assert client.post("/v1/dumps", json=body).status_code == 201
    return path


def test_a_corrupted_log_is_refused_at_start_naming_the_file(tmp_path):
    path = logged(tmp_path / "burden.db", 8)
    corrupt(path)
    assert_refused(serve(path), str(path), "damaged", "restore it from a backup")


def test_a_log_whose_write_ahead_log_header_is_damaged_is_refused(tmp_path):
    """SQLite would ignore the write-ahead log a kill -9 left, and the dumps it holds, and start."""
    with running_server(tmp_path) as server:
        for body in charge_bodies("wal", 2):
            assert httpx.post(f"{server.url}/v1/dumps", json=body, timeout=30).status_code == 201
        server.kill9()
    damage_wal_header(server.db_path)
    wal = tmp_path / "burden.db-wal"
    assert_path_refused(serve(server.db_path), wal, f"the header of the write-ahead log {wal} is damaged",
                        "restore the log from a backup, or move it away")


def test_a_log_truncated_mid_page_is_refused(tmp_path):
    """Cut inside its last page, the file passes PRAGMA quick_check (and integrity_check): the
    bytes past its end read as zeros, and the last dump's answer is damaged."""
    path = logged(tmp_path / "burden.db", 8)
    with open(path, "r+b") as file:
        file.truncate(path.stat().st_size - 1500)
    assert_refused(serve(path), str(path), "damaged", "1500 bytes shorter than its pages")


@pytest.mark.parametrize("content, words", [
    (b"not a database at all, a text file" * 200, ("damaged", "file is not a database")),
    (None, ("not a burden dump log", "readings")),
])
def test_a_foreign_file_is_refused_naming_it(tmp_path, content, words):
    path = tmp_path / "other.db"
    if content is None:
        with sqlite3.connect(path) as connection:
            connection.execute("CREATE TABLE readings (t TEXT, value REAL)")
    else:
        path.write_bytes(content)
    assert_refused(serve(path), str(path), *words)


def test_a_log_of_a_schema_this_version_does_not_know_is_refused(tmp_path):
    with sqlite3.connect(logged(tmp_path / "burden.db")) as connection:
        connection.execute("UPDATE alembic_version SET version_num = '0099'")
    assert_refused(serve(tmp_path / "burden.db"), "revision '0099'", "does not know")


def test_another_programs_database_at_a_revision_named_as_burdens_is_refused_and_left_alone(tmp_path):
    path = tmp_path / "app.db"
    with sqlite3.connect(path) as connection:
        connection.execute("CREATE TABLE users (id INTEGER PRIMARY KEY, name TEXT)")
        connection.execute("CREATE TABLE alembic_version (version_num VARCHAR(32) NOT NULL)")
        connection.execute("INSERT INTO alembic_version VALUES ('0001')")
    assert_refused(serve(path), str(path), "not a burden dump log", "revision '0001'", "no table dumps, snapshots")
    with sqlite3.connect(path) as connection:
        assert connection.execute("SELECT version_num FROM alembic_version").fetchall() == [("0001",)]
        assert {row[0] for row in connection.execute("SELECT name FROM sqlite_master")} == {"users", "alembic_version"}


def test_a_missing_folder_or_a_folder_as_the_database_is_refused(tmp_path):
    """Each named the path twice: "error: <path>: <path> is a folder; ..."."""
    assert_path_refused(serve(tmp_path / "nowhere" / "burden.db"), tmp_path / "nowhere",
                        f"the folder {tmp_path / 'nowhere'} does not exist; create it first")
    assert_path_refused(serve(tmp_path), tmp_path, f"{tmp_path} is a folder, not a file; give a file's name")


def looped(path: Path) -> Path:
    """``path`` made a symbolic link to itself, a loop that no lookup through it gets out of."""
    path.symlink_to(path.name)
    return path


LOOP, TOO_LONG = os.strerror(errno.ELOOP), os.strerror(errno.ENAMETOOLONG)
LOG_PATHS = {  # how the log's path is made, and what the refusal says besides its setting
    "a loop of links for its folder": (lambda tmp: looped(tmp / "plant") / "burden.db",
                                       (LOOP, "fix or remove the link")),
    "a loop of links for the file": (lambda tmp: looped(tmp / "burden.db"), (LOOP, "fix or remove the link")),
    "the loop in a SQLite URL": (lambda tmp: f"sqlite:///{looped(tmp / 'plant') / 'burden.db'}", (LOOP,)),
    "a folder's name too long": (lambda tmp: tmp / ("p" * 300) / "burden.db", (TOO_LONG, "shorter")),
    "the file's name too long": (lambda tmp: tmp / ("b" * 300 + ".db"), (TOO_LONG, "shorter")),
    "a file for its folder": (lambda tmp: touched(tmp / "plant") / "burden.db", ("plant is a file, not a folder",)),
    "a file further up": (lambda tmp: touched(tmp / "plant") / "logs" / "burden.db",
                          ("plant is a file, not a folder",)),
    "a user unknown here": (lambda tmp: "~no-such-user-of-burden/burden.db",
                            ("home folder of a user no-such-user-of-burden", "no such user", "give the full path")),
}


def touched(path: Path) -> Path:
    path.write_text("")
    return path


def fifo(path: Path) -> Path:
    """A named pipe at ``path``, which no one writes: reading it would wait for ever."""
    os.mkfifo(path)
    return path


def unix_socket(path: Path) -> Path:
    """A socket file at ``path``, as a program listening on it leaves one."""
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(path))
    return path


NO_FILES = {  # what is at a path given for a file, and what the refusal says of it
    "a loop of symbolic links": (lambda tmp: looped(tmp / "given"), (LOOP, "fix or remove the link")),
    "a folder": (lambda tmp: tmp, ("is a folder, not a file; give a file's name",)),
    "a named pipe": (lambda tmp: fifo(tmp / "given"), ("is a named pipe (FIFO), not a file",)),
    "a character device": (lambda tmp: Path("/dev/null"), ("/dev/null is a character device, not a file",)),
}


@pytest.mark.parametrize("where", LOG_PATHS)
def test_a_log_path_that_cannot_be_looked_up_is_refused_naming_the_setting_and_the_reason(tmp_path, where):
    """A loop of symbolic links was a traceback (RuntimeError from Path.resolve, status 1), as was a
    name too long (from Path.is_dir) and a ~user with no home; a file where a folder of the path
    should be was said to be "the folder ... does not exist"."""
    make, words = LOG_PATHS[where]
    given = make(tmp_path)
    done = serve(given)
    error = assert_refused(done, "error: --db: ", *words, "(--db or BURDEN_DB)")
    assert "does not exist" not in done.stderr
    assert error.count(str(given)) <= 1, error  # was "error: <path>: <path> ..."


@pytest.mark.parametrize("where", ["a named pipe", "a character device"])
def test_a_device_or_named_pipe_as_the_log_is_refused_before_sqlite_opens_it(tmp_path, where):
    """Was "the storage of the dump log failed: disk I/O error; check the disk", after a lock file
    was made beside it (/dev/null.lock)."""
    make, words = NO_FILES[where]
    path = make(tmp_path)
    done = serve(path)
    assert_path_refused(done, path, *words, "give a file's name (--db or BURDEN_DB)")
    assert "storage" not in done.stderr
    if path.parent == tmp_path:
        assert not path.with_name(path.name + ".lock").exists()


def test_a_socket_as_the_log_is_refused_naming_the_setting(tmp_path):
    """Was "the storage of the dump log failed: unable to open database file"."""
    path = unix_socket(tmp_path / "burden.db")
    assert_path_refused(serve(path), path, f"{path} is a socket, not a file")


NOT_FILES_BESIDE = {  # what is where SQLite or the lock would keep a file beside the log, and what it is said to be
    "a named pipe": (fifo, "a named pipe (FIFO)"),
    "a folder": (lambda path: path.mkdir() or path, "a folder"),
}


@pytest.mark.parametrize("where", NOT_FILES_BESIDE)
@pytest.mark.parametrize("name", ["burden.db-wal", "burden.db-shm"])
def test_no_file_as_the_write_ahead_log_or_wal_index_is_refused_naming_it(tmp_path, name, where):
    """A named pipe for the -wal held the start for ever (the header check waited for a writer); for
    the -shm it was "disk I/O error; check the disk". A folder was said to have "2 names (hard links)"
    (a folder's own link count)."""
    make, kind = NOT_FILES_BESIDE[where]
    path = make(tmp_path / name)
    assert_path_refused(serve(tmp_path / "burden.db"), path, f"{path} is {kind}, not a file, where SQLite keeps a "
                        "file of the log; move it away")
    assert not (tmp_path / "burden.db").exists()


LOCK_FILES = {**NOT_FILES_BESIDE, "a socket": (unix_socket, "a socket"),
              "a link to a device": (lambda path: path.symlink_to("/dev/null") or path, "a character device")}


@pytest.mark.parametrize("where", LOCK_FILES)
def test_no_file_as_the_lock_file_is_refused_naming_it_and_the_fix(tmp_path, where):
    """A named pipe was "cannot open the lock file: File or stream is not seekable.", a folder "Is a
    directory", a socket "No such device or address", a device "cannot be written: Invalid argument"."""
    make, kind = LOCK_FILES[where]
    lock = make(tmp_path / "burden.db.lock")
    done = serve(tmp_path / "burden.db")
    assert_path_refused(done, lock, f"the lock file {lock} is {kind}, not a file; remove it")
    assert "seekable" not in done.stderr and not (tmp_path / "burden.db").exists()


def test_a_database_name_too_long_for_its_lock_file_names_the_setting_and_the_fix(tmp_path):
    """251 bytes fit, the lock file's 256 do not: was "<path>.lock: cannot open the lock file: File name
    too long", without the setting or what to do."""
    path = tmp_path / ("d" * 251)
    assert_path_refused(serve(path), f"{path}.lock", f"the lock file {path}.lock cannot be opened ({TOO_LONG})",
                        "the database's name must be 5 bytes shorter", "give a shorter one")


@pytest.mark.parametrize("where", NO_FILES)
def test_a_furnace_file_that_is_no_file_to_read_is_refused_naming_the_setting(tmp_path, where):
    """A loop of links was "error: furnace_file: cannot read X: [Errno 40] Too many levels of symbolic
    links: 'X'", the model's field and the path twice; a named pipe held the start for ever."""
    make, words = NO_FILES[where]
    done = serve(tmp_path / "f.db", furnace_file=str(make(tmp_path)))
    assert_refused(done, "error: --furnace: ", *words, "(--furnace or BURDEN_FURNACE_FILE)")
    assert "error: furnace_file" not in done.stderr and "Errno" not in done.stderr


def test_a_looped_log_path_from_the_environment_is_refused_the_same(tmp_path):
    done = subprocess.run(burden_command() + ["serve", "--port", "1"],
                          env=environment({"db": str(looped(tmp_path / "plant") / "burden.db")}),
                          capture_output=True, text=True, timeout=START_TIMEOUT_S, check=False)
    assert_path_refused(done, tmp_path / "plant", f"the folder {tmp_path / 'plant'} cannot be reached ({LOOP})")


@pytest.mark.parametrize("name", ["burden.db-wal", "burden.db-shm"])
def test_a_write_ahead_log_or_wal_index_that_cannot_be_looked_up_is_refused_with_the_reason(tmp_path, name):
    """Was "the storage of the dump log failed: unable to open database file; check the disk"."""
    looped(tmp_path / name)
    assert_path_refused(serve(tmp_path / "burden.db"), tmp_path / name, f"{tmp_path / name} cannot be reached",
                        LOOP, "fix or remove the link")


def test_an_empty_api_key_is_refused(tmp_path):
    assert_refused(serve(tmp_path / "k.db", api_key=""), "BURDEN_API_KEY", "empty")
    assert_refused(serve(tmp_path / "k.db", api_key="   "), "BURDEN_API_KEY", "empty")


def test_a_furnace_file_that_is_not_utf8_is_refused_by_burden_serve(tmp_path):
    furnace = tmp_path / "furnace.toml"
    furnace.write_bytes(b'name = "Hochofen \xfc"\n')
    assert_refused(serve(tmp_path / "f.db", furnace_file=str(furnace)), str(furnace), "not UTF-8")


@pytest.mark.parametrize("effects, words", [
    ("{landing: surface", ("BURDEN_DUMP_EFFECTS", "not valid JSON")),
    ('["landing"]', ("bad setting: BURDEN_DUMP_EFFECTS: must be a JSON object, not an array",)),
    ('{"coriolis": "maybe"}', ("bad setting: BURDEN_DUMP_EFFECTS: coriolis: must be true or false",)),
    ('{"sideways": true}', ("bad setting: BURDEN_DUMP_EFFECTS: unknown value 'sideways'", "landing")),
])
def test_bad_dump_effects_are_refused_naming_the_setting(tmp_path, effects, words):
    assert_refused(serve(tmp_path / "e.db", dump_effects=effects), *words)


@pytest.mark.parametrize("setting, value, words", [
    ("dump_preset", "nosuch", "bad setting: BURDEN_DUMP_PRESET: unknown value 'nosuch'; valid values are improved"),
    ("dump_numerics", '{"ode_rtol": -1}', "bad setting: BURDEN_DUMP_NUMERICS: ode_rtol: must lie in"),
    ("dump_numerics", '{"rtol": 1e-8}', "bad setting: BURDEN_DUMP_NUMERICS: unknown value 'rtol'"),
])
def test_a_bad_dump_scene_is_refused_naming_its_setting(tmp_path, setting, value, words):
    assert_refused(serve(tmp_path / "s.db", **{setting: value}), words)


def test_a_clean_stop_leaves_the_log_and_its_lock_file_which_the_repository_ignores(tmp_path):
    with running_server(tmp_path) as server:
        pass
    left = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(server.db_path.name))
    assert left == ["burden.db", "burden.db.lock"]  # the lock file stays (docs/service.md, "One process per log")
    lines = (Path(__file__).resolve().parents[2] / ".gitignore").read_text().splitlines()
    patterns = [line for line in lines if line and not line.startswith(("#", "/"))]
    for name in left + ["burden.db-wal", "burden.db-shm"]:
        assert any(fnmatch.fnmatch(name, pattern) for pattern in patterns), name

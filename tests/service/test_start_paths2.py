"""Start-up refusals of ``--db`` paths, against real ``burden serve`` processes: the ``~user`` of a path
said once, a read-only file system, a full one, and links SQLite will not follow where it keeps the
log's files; and a log's folder removed while it is served."""

from __future__ import annotations

import errno
import os
import shutil
import sqlite3
import subprocess
from pathlib import Path

import httpx
import pytest

from burden.service.bench.server import burden_command, environment, running_server
from tests.service.api_bodies import charge_bodies
from tests.service.test_api_start import START_TIMEOUT_S, assert_path_refused, assert_refused, serve

SETPRIV = shutil.which("setpriv")
UID_WITHOUT_ENTRY = 4242
"""A uid that the user database has no entry for (checked where it is used)."""


def test_a_user_unknown_here_is_named_once():
    done = serve("~no-such-user-of-burden/burden.db")
    error = assert_refused(done, "error: --db: ~no-such-user-of-burden/burden.db names the home folder of a user "
                                 "no-such-user-of-burden, and there is no such user here; give the full path "
                                 "(--db or BURDEN_DB)")
    assert error.count("~no-such-user-of-burden") == 1, error


def test_a_tilde_for_a_user_without_a_home_is_refused(tmp_path):
    import pwd

    if os.geteuid() != 0 or SETPRIV is None:
        pytest.skip("needs root and setpriv (util-linux), to run burden serve as a uid with no home")
    with pytest.raises(KeyError):
        pwd.getpwuid(UID_WITHOUT_ENTRY)
    env = {k: v for k, v in environment({}).items() if k != "HOME"}
    command = [SETPRIV, f"--reuid={UID_WITHOUT_ENTRY}", f"--regid={UID_WITHOUT_ENTRY}", "--clear-groups",
               *burden_command(), "serve", "--port", "1", "--db", "~/burden.db"]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=START_TIMEOUT_S, check=False,
                          cwd=tmp_path)
    if "Permission denied" in done.stderr and "error: --db" not in done.stderr:
        pytest.skip(f"uid {UID_WITHOUT_ENTRY} cannot run this burden: {done.stderr.strip()[-300:]}")
    assert_refused(done, "error: --db: ~/burden.db names the home folder of the user this runs as, which has none "
                         "here (no HOME, nor an entry in the user database); give the full path (--db or BURDEN_DB)")


@pytest.fixture
def mount(tmp_path):
    """``mount(*arguments, target)``: a mount, or a skip naming why there can be none here; each one
    unmounted after the test."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("needs root and mount(8), to mount a file system for the test")
    targets = []

    def mount_one(*arguments: str, target: Path) -> Path:
        done = subprocess.run(["mount", *arguments, str(target)], capture_output=True, text=True, check=False)
        if done.returncode != 0:
            pytest.skip(f"mounting is not permitted here (mount {' '.join(arguments)}: {done.stderr.strip()})")
        if target not in targets:  # a remount is unmounted with the mount
            targets.append(target)
        return target

    yield mount_one
    for target in reversed(targets):
        subprocess.run(["umount", str(target)], check=True)


def read_only_tmpfs(mount, folder: Path, *files: str) -> Path:
    """``folder``, a tmpfs holding empty ``files``, then mounted read-only."""
    folder.mkdir()
    mount("-t", "tmpfs", "-o", "size=1m", "tmpfs", target=folder)
    for name in files:
        (folder / name).write_text("")
    mount("-o", "remount,ro", target=folder)
    return folder


READ_ONLY = ("(Read-only file system): the file system that holds it is mounted read-only; mount it read-write, or "
             "choose another folder")


@pytest.mark.parametrize("files, done", [((), "made"), (("burden.db.lock",), "opened")])
def test_a_log_on_a_read_only_file_system_is_refused_as_such(tmp_path, mount, files, done):
    """Its lock file cannot be made, or opened to be written: the system's reason was said, without the fix."""
    folder = read_only_tmpfs(mount, tmp_path / "plant", *files)
    lock = folder / "burden.db.lock"
    assert_path_refused(serve(folder / "burden.db"), lock, f"the lock file {lock} cannot be {done} {READ_ONLY}")


def test_a_log_file_mounted_read_only_is_refused_as_such_not_as_permission_denied(tmp_path, mount):
    """A read-only bind mount of the file (a container's ``-v burden.db:/data/burden.db:ro``) in a
    folder that may be written: "Permission denied ...: give it that permission", which root has."""
    with sqlite3.connect(tmp_path / "burden.db"):
        pass
    mount("--bind", "-o", "ro", str(tmp_path / "burden.db"), target=tmp_path / "burden.db")
    done = serve(tmp_path / "burden.db")
    assert_path_refused(done, tmp_path / "burden.db", f"{tmp_path / 'burden.db'} cannot be opened {READ_ONLY}")
    assert "Permission denied" not in done.stderr


def full_tmpfs(mount, folder: Path, **files: str) -> Path:
    """``folder``, a small tmpfs holding ``files`` (name: text), then filled up."""
    folder.mkdir()
    mount("-t", "tmpfs", "-o", "size=64k", "tmpfs", target=folder)
    for name, content in files.items():
        (folder / name).write_text(content)
    with open(folder / "filler", "wb", buffering=0) as filler, pytest.raises(OSError) as full:
        while True:
            filler.write(bytes(4096))
    assert full.value.errno == errno.ENOSPC
    return folder


def test_a_log_on_a_full_file_system_whose_lock_file_cannot_be_written_is_refused(tmp_path, mount):
    """The holder's line, buffered, was written again as the lock file was closed: a traceback."""
    folder = full_tmpfs(mount, tmp_path / "plant")
    lock = folder / "burden.db.lock"
    assert_path_refused(serve(folder / "burden.db"), lock, f"the lock file {lock} cannot be written (No space left "
                        "on device): the file system that holds it is full; make room on it, or choose another folder")


def test_a_log_on_a_full_file_system_says_so_where_sqlite_says_the_storage_failed(tmp_path, mount):
    """A lock file left by an earlier start is written again in the room it had; SQLite then has none
    for the log, and said only "check the disk"."""
    folder = full_tmpfs(mount, tmp_path / "plant", **{"burden.db.lock": "pid 1 on plant since 2026-01-01\n"})
    assert_refused(serve(folder / "burden.db"), f"error: {folder / 'burden.db'}: the storage of the dump log failed",
                   "the file system that holds it has no room left, which is likely why: make room on it, or "
                   "choose another folder (--db or BURDEN_DB)")


@pytest.mark.parametrize("name, target", [("burden.db-wal", "nowhere"), ("burden.db-wal", "saved-wal"),
                                          ("burden.db-shm", "saved-shm")])
def test_a_write_ahead_log_or_wal_index_that_is_a_symbolic_link_is_refused_naming_it(tmp_path, name, target):
    """SQLite does not follow one: "the storage of the dump log failed: unable to open database file;
    check the disk", and the database file was made before."""
    if target != "nowhere":
        (tmp_path / target).write_bytes(b"")
    link = tmp_path / name
    link.symlink_to(target)
    done = serve(tmp_path / "burden.db")
    assert_path_refused(done, link, f"{link} is a symbolic link (to {target}), which SQLite does not follow where "
                        "it keeps a file of the log; move the file it leads to in its place, or remove the link if "
                        "it leads to none")
    assert not (tmp_path / "burden.db").exists()


def test_a_log_whose_folder_is_removed_while_serving_takes_no_dump_and_is_not_ready(tmp_path):
    """SQLite would go on writing to the removed files, and every dump taken then would be lost; nor
    is a new log begun where a folder of that name is made again."""
    folder = tmp_path / "plant"
    with running_server(folder) as server, httpx.Client(base_url=server.url, timeout=30) as http:
        first, second = charge_bodies("rm", 1)
        assert http.post("/v1/dumps", json=first).status_code == 201
        shutil.rmtree(folder)
        for _ in range(2):  # the folder gone, then made again, empty
            refused = http.post("/v1/dumps", json=second)
            assert refused.status_code == 503, refused.text
            assert f"{server.db_path} was removed or replaced" in refused.json()["detail"][0]["reason"]
            ready = http.get("/readyz")
            assert ready.status_code == 503 and ready.json()["fault"]["kind"] == "storage_fault", ready.text
            folder.mkdir(exist_ok=True)
        assert http.get("/v1/state").json()["dumps_logged"] == 1
        assert list(folder.iterdir()) == []


@pytest.mark.parametrize("option, variable, words", [
    ("--db", "db", "give a SQLite file path or a SQLAlchemy URL, or leave it unset for burden.db"),
    ("--furnace", "furnace_file", "give a furnace TOML file, or leave it unset for the paper's furnace"),
])
def test_an_empty_path_is_refused_naming_the_setting_not_taken_for_the_current_folder(tmp_path, option, variable,
                                                                                      words):
    """It was "<the current folder> is a folder, not a file"."""
    db = [] if option == "--db" else ["--db", str(tmp_path / "burden.db")]
    given = subprocess.run(burden_command() + ["serve", "--port", "1", *db, option, ""], env=environment({}),
                           capture_output=True, text=True, timeout=START_TIMEOUT_S, check=False, cwd=tmp_path)
    assert_refused(given, f"error: bad setting: {option}: is empty: {words}")
    from_environment = subprocess.run(burden_command() + ["serve", "--port", "1", *db],
                                      env=environment({variable: " "}), capture_output=True, text=True,
                                      timeout=START_TIMEOUT_S, check=False, cwd=tmp_path)
    assert_refused(from_environment, f"error: bad setting: BURDEN_{variable.upper()}: is empty: {words}")

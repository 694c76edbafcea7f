"""Start-up refusals for what the user ``burden serve`` runs as may not do (``EACCES``), against real
processes run as an unprivileged user: root, which the tests run as, may read, write and search
anything, so these need root to switch to another user, and ``setpriv`` (util-linux) to do it."""

from __future__ import annotations

import errno
import os
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from burden.service.bench.server import burden_command, environment
from tests.service.test_api_start import START_TIMEOUT_S, assert_refused

NOBODY = 65534
"""The unprivileged user (and group) the refused processes run as."""
DENIED = os.strerror(errno.EACCES)
SETPRIV = shutil.which("setpriv")


def as_nobody() -> list[str]:
    return [SETPRIV, f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups"]


@pytest.fixture(scope="module")
def unprivileged():
    """Skip where no process can be run as another user that can run this ``burden``."""
    if os.geteuid() != 0:
        pytest.skip("needs root, to run burden serve as another user (as this user, permissions are the user's own)")
    if SETPRIV is None:
        pytest.skip("needs setpriv (util-linux), to run burden serve as another user")
    probe = subprocess.run(as_nobody() + burden_command() + ["--help"], capture_output=True, text=True,
                           timeout=START_TIMEOUT_S, check=False)
    if probe.returncode != 0:
        pytest.skip(why_others_cannot_run(Path(os.path.realpath(sys.executable)), probe.stderr))


def why_others_cannot_run(interpreter: Path, stderr: str) -> str:
    """Why uid ``NOBODY`` could not run this ``burden`` (``stderr`` its probe's): the first folder on the
    way to the ``interpreter`` that other users may not search (a pyenv under a 0700 home), else the probe's
    own words (a package they may not read, say)."""
    closed = next((folder for folder in reversed(interpreter.parents) if not folder.stat().st_mode & stat.S_IXOTH),
                  None)
    if closed is None:
        return f"uid {NOBODY} cannot run this burden: {stderr.strip()[-300:]}"
    return (f"uid {NOBODY} cannot execute the interpreter {interpreter}: the folder {closed} (mode "
            f"{stat.S_IMODE(closed.stat().st_mode):o}) may not be searched by other users; run the tests with a "
            "Python that other users may run, in a venv whose folders they may read (.ci/run makes its venv's "
            "folder 755)")


def test_the_skip_reason_names_the_folder_other_users_may_not_search():
    """Under a temporary folder of the system's, which every user may search: pytest's ``tmp_path`` is
    under one only root may."""
    with tempfile.TemporaryDirectory() as top:
        home = Path(top) / "home"
        interpreter = home / "pyenv" / "bin" / "python3"
        interpreter.parent.mkdir(parents=True)
        interpreter.write_text("")
        Path(top).chmod(0o755)
        home.chmod(0o700)
        reason = why_others_cannot_run(interpreter, "setpriv: failed to execute: Permission denied")
    assert reason.startswith(f"uid {NOBODY} cannot execute the interpreter {interpreter}: the folder {home} (mode "
                             "700) may not be searched by other users"), reason


@pytest.fixture
def folder(unprivileged):
    """A folder of root's that every user may search and read, but only root write: pytest's own
    ``tmp_path`` is under a folder only root may search."""
    path = Path(tempfile.mkdtemp(prefix="burden-permissions-"))
    path.chmod(0o755)
    yield path
    shutil.rmtree(path)


def owned(path: Path, mode: int, by_nobody: bool = False) -> Path:
    """``path`` with permission bits ``mode``, root's or ``nobody``'s."""
    path.chmod(mode)
    if by_nobody:
        os.chown(path, NOBODY, NOBODY)
    return path


def made(path: Path) -> Path:
    path.write_text("")
    return path


def serve(db: Path, port: int = 1, **settings) -> subprocess.CompletedProcess:
    """``burden serve`` run as ``nobody``, expected to refuse to start before it listens."""
    return subprocess.run(as_nobody() + burden_command() + ["serve", "--host", "127.0.0.1", "--port", str(port),
                                                            "--db", str(db)],
                          env=environment(settings), capture_output=True, text=True, timeout=START_TIMEOUT_S,
                          check=False)


def assert_denied(done: subprocess.CompletedProcess, path: Path, *words: str, setting: str = "--db or BURDEN_DB"):
    """A refusal for ``setting`` naming ``path`` once, the system's "Permission denied" and ``words``."""
    option = setting.split()[0]
    error = assert_refused(done, f"error: {option}: ", f"{path} cannot be", f"({DENIED}): the user this runs as "
                           "may not", *words, "give it that permission", f"({setting})")
    assert error.count(str(path)) == 1, error


def test_a_folder_it_may_not_write_is_refused_for_the_lock_file_it_cannot_make(folder):
    """Was "<path>.lock: cannot open the lock file: Permission denied", without what to do."""
    lock = folder / "burden.db.lock"
    assert_denied(serve(folder / "burden.db"), lock, f"the lock file {lock} cannot be made",
                  "make files in its folder", "or choose another folder")
    assert not lock.exists()


def test_a_lock_file_it_may_not_write_is_refused(folder):
    lock = owned(made(folder / "burden.db.lock"), 0o644)
    owned(folder, 0o755, by_nobody=True)
    assert_denied(serve(folder / "burden.db"), lock, f"the lock file {lock} cannot be opened", "may not write it")


def test_a_folder_it_may_not_write_is_refused_where_the_lock_file_is_already_its(folder):
    """The lock file stays after a stop, so a folder given to another user later has one: SQLite then
    said "the storage of the dump log failed: unable to open database file; check the disk"."""
    owned(made(folder / "burden.db.lock"), 0o644, by_nobody=True)
    done = serve(folder / "burden.db")
    assert_denied(done, folder, f"the folder {folder} cannot be written", "make files in it, where SQLite keeps "
                  "the log's files", "or choose another folder")
    assert "storage" not in done.stderr and not (folder / "burden.db").exists()


@pytest.mark.parametrize("mode", [0o600, 0o644], ids=["unreadable", "read-only"])
def test_a_log_it_may_not_read_and_write_is_refused(folder, mode):
    """Was "the storage of the dump log failed: unable to open database file" (unreadable) or
    "attempt to write a readonly database" (read-only); "check the disk" either way."""
    owned(folder, 0o755, by_nobody=True)
    log = owned(made(folder / "burden.db"), mode)
    done = serve(log)
    assert_denied(done, log, f"{log} cannot be opened", "read and write it")
    assert "storage" not in done.stderr


def test_a_log_it_may_read_and_write_passes_the_checks(folder):
    """The control of the refusals above: as nobody's, the log is held, checked and migrated, and only
    the port, which another socket listens on, is refused."""
    owned(folder, 0o755, by_nobody=True)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        done = serve(folder / "burden.db", taken.getsockname()[1])
    assert_refused(done, "error: --port: ", "is already in use")
    assert (folder / "burden.db").stat().st_uid == NOBODY


def test_a_folder_it_may_not_search_is_refused(folder):
    """Root searches any folder, so this was not tested."""
    closed = folder / "closed"
    closed.mkdir(mode=0o700)
    log = closed / "burden.db"
    assert_denied(serve(log), log, f"{log} cannot be reached", "search a folder in the path",
                  "or choose another folder")


def test_a_furnace_file_it_may_not_read_is_refused_naming_the_setting(folder):
    """Was "cannot read X: Permission denied", without what to do (``--furnace`` itself is refused by
    the command line before: "path X is not readable")."""
    owned(folder, 0o755, by_nobody=True)
    furnace = owned(made(folder / "furnace.toml"), 0o600)
    done = serve(folder / "burden.db", furnace_file=str(furnace))
    assert_denied(done, furnace, "read it", "or choose another file", setting="--furnace or BURDEN_FURNACE_FILE")

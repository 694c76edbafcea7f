"""Start-up refusals of ``--db`` paths, against real ``burden serve`` processes: the ``~user`` of a path
said once, a read-only file system, a full one, and links SQLite will not follow where it keeps the
log's files."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

from burden.service.bench.server import burden_command, environment
from tests.service.test_api_start import START_TIMEOUT_S, assert_refused, serve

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

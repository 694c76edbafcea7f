"""A real ``burden serve`` subprocess: a port the system picks, fresh SQLite file, ready when /readyz is.

``burden bench speed`` measures the service through it, and the tests use it to test over real
HTTP. Usage::

    from burden.service.bench.server import running_server

    def test_something(tmp_path):
        with running_server(tmp_path, api_key="secret", snapshot_every=5) as server:
            httpx.get(f"{server.url}/healthz")
            server.kill9()        # SIGKILL, as a power cut would
            server.restart()      # same database (and port when free), waits for /readyz again

Keyword arguments become ``BURDEN_<NAME>`` variables (``api_key="k"`` is ``BURDEN_API_KEY=k``;
dicts are passed as JSON). The server's stdout and stderr (JSON log lines) are appended to
``server.log_path``; :meth:`Server.log_lines` parses them.

The server is started with ``--port 0`` and the port is read from its ``listening`` line, so no
other process can take it between being picked and being listened on (docs/service.md,
"Settings"). A release from before port 0 was allowed, as ``burden bench speed --previous`` may
run, refuses it; that one is given a port found free, and another if that is taken meanwhile.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from burden.model.errors import BurdenError

READY_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 15.0


class ServerNotReady(BurdenError):
    """``burden serve`` could not be started, exited, or did not answer ``/readyz`` in time; ``log`` is
    what it wrote."""

    def __init__(self, command: list[str], log_path: Path, cause: str = "did not become ready"):
        self.log = log_path.read_text(errors="replace") if log_path.exists() else ""
        super().__init__(" ".join(command + ["serve"]), f"{cause}; its log:\n{self.log}")


def free_port() -> int:
    """A port free now, for a release that refuses ``--port 0``: another process may take it before that
    release listens on it."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def log_text(path: Path, offset: int = 0) -> str:
    """What a log holds from byte ``offset`` on."""
    with open(path, "rb") as log:
        log.seek(offset)
        return log.read().decode(errors="replace")


def json_lines(path: Path, offset: int = 0) -> list[dict]:
    """The JSON objects among a log's lines, from byte ``offset`` on (other lines are skipped)."""
    lines = []
    for line in log_text(path, offset).splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            value = json.loads(line)
            if isinstance(value, dict):
                lines.append(value)
    return lines


def logged_port(process: subprocess.Popen, log_path: Path, offset: int = 0, timeout: float = READY_TIMEOUT_S) -> int:
    """The port that a ``burden serve`` logging to ``log_path`` (from byte ``offset`` on) says it listens
    on, in its ``listening`` line (``--port 0`` included); 0 if it exits first or says nothing in time."""
    deadline = time.monotonic() + timeout
    while process.poll() is None and time.monotonic() < deadline:
        for line in json_lines(log_path, offset):
            if line.get("event") == "listening" and line.get("port"):
                return line["port"]
        time.sleep(0.05)
    return 0


def burden_command() -> list[str]:
    """The installed ``burden`` script next to this interpreter, else the same entry point via ``-c``."""
    script = Path(sys.executable).with_name("burden")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "from burden.service.console import main; main()"]


def environment(settings: dict) -> dict[str, str]:
    """``os.environ`` without any ``BURDEN_*`` variable, plus ``settings`` as ``BURDEN_*``."""
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("BURDEN_")}
    for name, value in settings.items():
        env[f"BURDEN_{name.upper()}"] = json.dumps(value) if isinstance(value, (dict, list)) else str(value)
    return env


@dataclass
class Server:
    """One ``burden serve`` process on ``url``, logging to ``log_path``, with its database at ``db_path``."""

    db_path: Path
    log_path: Path
    settings: dict = field(default_factory=dict)
    port: int = 0
    process: subprocess.Popen | None = None
    command: list[str] = field(default_factory=burden_command)
    """The ``burden`` to run: this package's by default, another release's for a side-by-side benchmark."""
    log_offset: int = field(default=0, init=False)
    """Where the output of the process last started begins in ``log_path``."""

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self):
        """Start the process and wait until /readyz answers 200: on the port it had (a restart) while that
        is free, else on a port the system picks (``--port 0``), as its ``listening`` line names it."""
        if self.port and self.serve_on(self.port):
            return self
        if self.serve_on(0):
            return self
        if self.refused_port_0():
            for _ in range(3):
                if self.serve_on(free_port()):
                    return self
        raise ServerNotReady(self.command, self.log_path)

    def serve_on(self, port: int) -> bool:
        """Run ``serve`` on ``port`` (0: one the system picks) until /readyz answers 200; False, the
        process ended, if it exits or does not become ready in time."""
        command = self.command + ["serve", "--host", "127.0.0.1", "--port", str(port), "--db", str(self.db_path)]
        with open(self.log_path, "ab") as log:
            self.log_offset = log.tell()
            try:
                self.process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                                                env=environment(self.settings))
            except OSError as exc:
                raise ServerNotReady(self.command, self.log_path, f"cannot be run: {exc.strerror}") from None
        self.port = port or logged_port(self.process, self.log_path, self.log_offset)
        if self.port and self.wait_ready():
            return True
        self.kill9()
        return False

    def refused_port_0(self) -> bool:
        """Whether the last start was refused for its ``--port 0``, as a release from before port 0 was
        allowed refuses it: ``error: bad setting: BURDEN_PORT: ...`` and status 2."""
        refusal = re.search(r"^error: bad setting: .*BURDEN_PORT: ", log_text(self.log_path, self.log_offset), re.M)
        return self.process.returncode == 2 and refusal is not None

    def wait_ready(self, timeout: float = READY_TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                return False
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(f"{self.url}/readyz", timeout=2.0).status_code == 200:
                    return True
            time.sleep(0.05)
        return False

    def stop(self):
        """SIGTERM (graceful shutdown), then SIGKILL if it does not exit in time."""
        if self.process is None or self.process.poll() is not None:
            return
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.kill9()

    def kill9(self):
        """SIGKILL: no shutdown code runs, as in a crash or a power cut of the process."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait()

    def restart(self):
        """Stop (if running) and start again on the same database, and the same port if it is free."""
        self.stop()
        return self.start()

    def log_lines(self) -> list[dict]:
        """The JSON log lines written so far (other lines are skipped)."""
        return json_lines(self.log_path)


@contextlib.contextmanager
def running_server(tmp_path: Path, command: list[str] | None = None, **settings) -> Iterator[Server]:
    """A started :class:`Server` with a fresh SQLite file under ``tmp_path``; stopped on exit.
    ``command`` runs another ``burden`` (another release) instead of this package's."""
    tmp_path = Path(tmp_path)
    tmp_path.mkdir(parents=True, exist_ok=True)
    server = Server(db_path=tmp_path / "burden.db", log_path=tmp_path / "burden-serve.log", settings=settings,
                    command=command or burden_command())
    server.start()
    try:
        yield server
    finally:
        server.stop()

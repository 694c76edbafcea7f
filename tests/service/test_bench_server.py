"""The bench's ``burden serve`` subprocess (service/bench/server.py) listens on the port that the
process names in its ``listening`` line, with this release and with one from before ``--port 0``."""

from __future__ import annotations

import shlex
import socket

import httpx

from burden.service.bench import server as bench_server
from burden.service.bench.server import burden_command, running_server


def listening_ports(server) -> list[int]:
    return [line["port"] for line in server.log_lines() if line.get("event") == "listening"]


def test_the_server_listens_on_the_port_burden_serve_picked_not_on_one_found_free(tmp_path, monkeypatch):
    """A port found free can be taken before the server listens on it: here every one is."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        monkeypatch.setattr(bench_server, "free_port", lambda: taken.getsockname()[1])
        with running_server(tmp_path) as server:
            assert httpx.get(f"{server.url}/readyz", timeout=30).status_code == 200
            assert listening_ports(server) == [server.port] and server.port != taken.getsockname()[1]
            port = server.port
            server.restart()
            assert listening_ports(server) == [port, port]


def test_a_release_that_refuses_port_0_gets_a_port_found_free(tmp_path):
    """As a release from before port 0 was allowed: ``--port 0`` is a bad setting, status 2."""
    old = tmp_path / "old-burden"
    old.write_text("#!/bin/sh\n"
                   'case " $* " in *" --port 0 "*)\n'
                   "  echo 'error: bad setting: BURDEN_PORT: Input should be greater than or equal to 1' >&2\n"
                   "  exit 2;;\n"
                   "esac\n"
                   f'exec {shlex.join(burden_command())} "$@"\n')
    old.chmod(0o755)
    with running_server(tmp_path / "run", command=[str(old)]) as server:
        assert httpx.get(f"{server.url}/readyz", timeout=30).status_code == 200
        assert "error: bad setting: BURDEN_PORT" in server.log_path.read_text()
        assert listening_ports(server) == [server.port]

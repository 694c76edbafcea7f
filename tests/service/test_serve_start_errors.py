"""``burden serve`` refusing a database it cannot use and an address it cannot listen on, as a real
process: ``error: <what>: <why>`` naming the option, exit status 2, never a traceback; and the port it
listens on named in its log, a port the system picks (``--port 0``) included."""

from __future__ import annotations

import importlib.util
import signal
import socket
import subprocess

import httpx
import pytest

from burden.service.bench.server import (
    STOP_TIMEOUT_S,
    burden_command,
    environment,
    json_lines,
    logged_port,
    running_server,
)
from burden.service.startup import listening_sockets
from tests.service.test_api_start import LOOP, START_TIMEOUT_S, assert_refused, fifo, looped


def serve(tmp_path, *options: str, **settings) -> subprocess.CompletedProcess:
    """``burden serve`` with ``options`` (after defaults of a fresh file and port 0), expected to refuse."""
    command = burden_command() + ["serve", "--port", "0", "--db", str(tmp_path / "burden.db"), *options]
    return subprocess.run(command, env=environment(settings), capture_output=True, text=True,
                          timeout=START_TIMEOUT_S, check=False)


@pytest.mark.skipif(importlib.util.find_spec("psycopg") is not None, reason="psycopg is installed here")
def test_a_database_url_whose_driver_is_not_installed_names_the_setting_and_the_module(tmp_path):
    done = serve(tmp_path, "--db", "postgresql+psycopg://burden:s3cret-pass@127.0.0.1:1/burden")
    assert_refused(done, "error: --db: ", "postgresql+psycopg://burden:***@127.0.0.1:1/burden", "'psycopg'",
                   "not installed", "BURDEN_DB")
    assert "s3cret-pass" not in done.stderr + done.stdout


def test_the_same_from_the_environment(tmp_path):
    done = subprocess.run(burden_command() + ["serve", "--port", "0"],
                          env=environment({"db": "nosuchdialect+nodriver://user@127.0.0.1/burden"}),
                          capture_output=True, text=True, timeout=START_TIMEOUT_S, check=False, cwd=tmp_path)
    assert_refused(done, "error: --db: ", "'nosuchdialect+nodriver'", "BURDEN_DB", "SQLite file path")


@pytest.mark.parametrize("url, words", [
    ("foo://bar", ("foo://bar", "'foo'", "SQLite file path")),
    ("postgresql://burden:s3cret-pass@db:no-port/burden", ("not a database URL", "SQLite file path")),
])
def test_a_database_url_sqlalchemy_cannot_use_is_refused(tmp_path, url, words):
    done = serve(tmp_path, "--db", url)
    assert_refused(done, "error: --db: ", *words)
    assert "s3cret-pass" not in done.stderr + done.stdout


@pytest.mark.parametrize("make, words", [
    (looped, (LOOP, "fix or remove the link")),
    (fifo, ("is a named pipe (FIFO), not a file; give a file's name",)),
])
def test_a_furnace_option_that_is_no_file_to_read_is_refused_naming_it(tmp_path, make, words):
    done = serve(tmp_path, "--furnace", str(make(tmp_path / "furnace.toml")))
    assert_refused(done, "error: --furnace: ", *words, "(--furnace or BURDEN_FURNACE_FILE)")
    assert "error: furnace_file" not in done.stderr


def test_a_port_another_program_listens_on_is_refused_naming_the_port(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = serve(tmp_path, "--host", "127.0.0.1", "--port", str(port))
    assert_refused(done, "error: --port: ", f"127.0.0.1:{port} is already in use", "BURDEN_PORT")


def test_the_port_of_a_running_burden_serve_is_refused_and_that_one_keeps_serving(tmp_path):
    with running_server(tmp_path / "first") as first:
        done = serve(tmp_path, "--host", "127.0.0.1", "--port", str(first.port))
        assert_refused(done, "error: --port: ", f"127.0.0.1:{first.port} is already in use")
        assert httpx.get(f"{first.url}/readyz", timeout=30).status_code == 200


@pytest.mark.parametrize("host, words", [
    ("999.1.1.1", ("'999.1.1.1'", "Name or service not known", "BURDEN_HOST")),
    ("192.0.2.1", ("192.0.2.1 is not an address of this machine", "BURDEN_HOST")),  # TEST-NET-1, never assigned
    ("a" * 64 + ".example", ("not a host name", "label", "BURDEN_HOST")),  # a label is 63 characters at most
    ("a..b", ("not a host name", "BURDEN_HOST")),
])
def test_a_host_that_is_no_address_of_this_machine_is_refused_naming_the_host(tmp_path, host, words):
    assert_refused(serve(tmp_path, "--host", host), "error: --host: ", *words)


def test_a_refused_address_comes_after_the_log_check_and_releases_the_log(tmp_path):
    """The log is still checked first (a held log is named, not the port), and a port refusal
    leaves the log free for the next start."""
    with running_server(tmp_path) as first:
        assert_refused(serve(tmp_path, "--port", str(first.port)), str(first.db_path), "held by another burden serve")
    assert_refused(serve(tmp_path, "--host", "192.0.2.1"), "error: --host: ")
    with running_server(tmp_path) as again:
        assert httpx.get(f"{again.url}/readyz", timeout=30).status_code == 200


def test_sigint_stops_the_server_cleanly(tmp_path):
    """The sockets are bound by burden serve now; Ctrl-C still ends it as uvicorn.run did: status 0."""
    with running_server(tmp_path) as server:
        server.process.send_signal(signal.SIGINT)
        assert server.process.wait(STOP_TIMEOUT_S) == 0
        log = server.log_path.read_text()
        assert "Traceback" not in log
        assert "Application shutdown complete." in [line.get("event") for line in server.log_lines()]


def test_listening_sockets_listen_on_every_address_of_the_name():
    sockets = listening_sockets("localhost", 0)
    try:
        port = sockets[0].getsockname()[1]
        assert all(sock.getsockname()[1] == port for sock in sockets)
        with socket.create_connection(("localhost", port), timeout=30):
            pass
        with pytest.raises(ValueError, match=r"^--port: .* is already in use"):
            listening_sockets("localhost", port)
    finally:
        for sock in sockets:
            sock.close()


@pytest.mark.parametrize("option, settings", [(["--port", "0"], {}), ([], {"port": 0})])
def test_port_0_listens_on_a_port_the_system_picks_and_names_it_in_the_listening_line(tmp_path, option, settings):
    log_path = tmp_path / "serve.log"
    with open(log_path, "wb") as log:
        process = subprocess.Popen(burden_command() + ["serve", *option, "--db", str(tmp_path / "burden.db")],
                                   stdout=log, stderr=subprocess.STDOUT, env=environment(settings))
    try:
        port = logged_port(process, log_path)
        assert port > 0, log_path.read_text()
        assert httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=30).status_code == 200
        (listening,) = [line for line in json_lines(log_path) if line.get("event") == "listening"]
        assert (listening["host"], listening["addresses"]) == ("127.0.0.1", [f"127.0.0.1:{port}"])
    finally:
        process.kill()
        process.wait()


def test_port_0_is_one_port_for_every_address_of_the_name(monkeypatch):
    loopbacks = [(socket.AF_INET, socket.SOCK_STREAM, 6, "", (address, 0)) for address in ("127.0.0.1", "127.0.0.2")]
    monkeypatch.setattr(socket, "getaddrinfo", lambda *args, **kwargs: loopbacks)
    sockets = listening_sockets("two-loopbacks", 0)
    try:
        assert [sock.getsockname()[0] for sock in sockets] == ["127.0.0.1", "127.0.0.2"]
        assert len({sock.getsockname()[1] for sock in sockets}) == 1 and sockets[0].getsockname()[1] > 0
    finally:
        for sock in sockets:
            sock.close()

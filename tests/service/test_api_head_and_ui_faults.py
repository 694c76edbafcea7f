"""HEAD over a real keep-alive connection (the next request on it is served, the server logs no
error), and the operator page on a damaged log (a 503 like the dump's own, never a 500)."""

from __future__ import annotations

import json
import socket
import sqlite3

import pytest

from burden.service.bench.server import running_server
from burden.service.config import Settings
from tests.service.api_bodies import charge_bodies
from tests.service.conftest import make_client
from tests.service.raw_http import read_answer, read_head

SOCKET_TIMEOUT_S = 30


def test_head_then_get_on_one_connection_are_both_answered_and_the_server_logs_no_error(tmp_path):
    with running_server(tmp_path) as server, \
            socket.create_connection(("127.0.0.1", server.port), SOCKET_TIMEOUT_S) as sock:
        for _ in range(2):
            sock.sendall(b"HEAD /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n")
            status, headers, rest = read_head(sock)
            assert status.startswith("HTTP/1.1 200") and int(headers["content-length"]) > 0 and rest == b""
            sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n")
            status, headers, body = read_answer(sock)
            assert status.startswith("HTTP/1.1 200") and "connection" not in headers
            assert len(body) == int(headers["content-length"]) and json.loads(body) == {"status": "ok"}
        sock.sendall(b"HEAD /v1/dumps/none-such HTTP/1.1\r\nHost: localhost\r\n\r\n")  # an error answer has a body too
        status, headers, rest = read_head(sock)
        assert status.startswith("HTTP/1.1 404") and int(headers["content-length"]) > 0 and rest == b""
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n")
        status, _, body = read_answer(sock)
        assert status.startswith("HTTP/1.1 200") and json.loads(body) == {"status": "ok"}
    # The server has stopped: its log is complete.
    text = server.log_path.read_text(errors="replace")
    assert "Traceback" not in text and "Content-Length" not in text
    assert not [line for line in server.log_lines() if line.get("level") in ("error", "critical")]
    requests = [(line["method"], line["route"], line["status"]) for line in server.log_lines()
                if line.get("event") == "request" and line.get("path") != "/readyz"]
    assert requests == [("HEAD", "/healthz", 200), ("GET", "/healthz", 200)] * 2 + [
        ("HEAD", "/v1/dumps/{dump_id}", 404), ("GET", "/healthz", 200)]


def test_head_is_counted_as_head_under_its_route(shared_client):
    assert shared_client.head("/v1/dumps/none-such").status_code == 404
    metrics = shared_client.get("/metrics").text
    assert 'method="HEAD",route="/v1/dumps/{dump_id}",status="404"' in metrics


@pytest.fixture
def damaged(tmp_path):
    """A client whose log holds three dumps, the latest with an answer that does not parse."""
    settings = Settings(db=str(tmp_path / "burden.db"))
    with make_client(settings) as client:
        bodies = charge_bodies("d", 3)
        for body in bodies:
            assert client.post("/v1/dumps", json=body).status_code == 201
        latest = bodies[-1]["dump_id"]
        with sqlite3.connect(settings.db) as connection:
            assert connection.execute("UPDATE dumps SET answer_json = '{garbage' WHERE dump_id = ?",
                                      (latest,)).rowcount == 1
        connection.close()
        yield client, latest


def test_a_damaged_answer_in_the_log_makes_the_operator_page_a_503_like_the_dump_itself(damaged):
    client, latest = damaged
    dump = client.get(f"/v1/dumps/{latest}")
    assert dump.status_code == 503
    [item] = dump.json()["detail"]
    assert item["type"] == "log_corrupt" and item["field"] == "dump_id" and latest in item["reason"]
    for page in ("/ui", "/ui/live"):
        answer = client.get(page)
        assert answer.status_code == 503, page
        assert answer.headers["content-type"] == "application/json"
        assert answer.json()["detail"] == dump.json()["detail"], page
    assert client.get("/readyz").json()["fault"]["kind"] == "log_corrupt"


def test_the_operator_page_is_a_503_when_the_damage_is_found_by_it_first(damaged):
    client, latest = damaged
    answer = client.get("/ui/live")
    assert answer.status_code == 503
    [item] = answer.json()["detail"]
    assert item["type"] == "log_corrupt" and latest in item["reason"] and "Retry-After" not in answer.headers
    assert client.get("/ui").json()["detail"] == answer.json()["detail"]

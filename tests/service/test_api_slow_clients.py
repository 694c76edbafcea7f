"""Slow and surplus clients against a real ``burden serve``, over raw sockets: half-sent requests
are closed after the head timeout, connections over the cap are answered 503 at once, an endless
head is answered 431, and a normal client is served or told 503, never left hanging or refused
by a descriptor shortage."""

from __future__ import annotations

import json
import socket

import pytest

from burden.service.bench.server import running_server
from burden.service.connections import MAX_HEAD_BYTES
from tests.service.raw_http import read_answer, read_until_closed

CAP = 20
HALF_SENT = CAP + 10
HEAD_TIMEOUT_S = 2
"""The server's head timeout: far longer than opening the test's connections takes."""
SOCKET_TIMEOUT_S = 30
"""Only a hung server makes a read wait this long."""
GET_HEALTHZ = b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"


def status_and_body(answer: bytes) -> tuple[int, dict]:
    head, _, body = answer.partition(b"\r\n\r\n")
    return int(head.split()[1]), json.loads(body) if body.startswith(b"{") else {}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("slow"), header_timeout_s=HEAD_TIMEOUT_S, max_connections=CAP) as s:
        yield s


def connect(server) -> socket.socket:
    return socket.create_connection(("127.0.0.1", server.port), timeout=SOCKET_TIMEOUT_S)


def test_half_sent_requests_are_closed_and_connections_over_the_cap_get_503(server):
    half_sent = [connect(server) for _ in range(HALF_SENT)]
    try:
        for sock in half_sent:
            sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")  # the blank line that ends the head never comes
        with connect(server) as normal:
            normal.sendall(GET_HEALTHZ)
            status, _ = status_and_body(read_until_closed(normal))
            assert status == 503  # the half-sent ones hold every place: a clean 503, not a hang
        answers = [status_and_body(read_until_closed(sock)) for sock in half_sent]
    finally:
        for sock in half_sent:
            sock.close()
    statuses = [status for status, _ in answers]
    assert set(statuses) == {408, 503} and statuses.count(503) >= HALF_SENT - CAP
    over = next(body for status, body in answers if status == 503)["detail"][0]
    assert over["type"] == "too_many_connections" and "BURDEN_MAX_CONNECTIONS" in over["reason"]
    timed_out = next(body for status, body in answers if status == 408)["detail"][0]
    assert timed_out["type"] == "header_timeout" and "BURDEN_HEADER_TIMEOUT_S" in timed_out["reason"]


def test_once_the_half_sent_are_gone_a_client_is_served_and_kept_alive(server):
    with connect(server) as sock:
        for _ in range(2):
            sock.sendall(GET_HEALTHZ)
            status, _, body = read_answer(sock)
            assert status.startswith("HTTP/1.1 200") and body == b'{"status":"ok"}'


def test_an_idle_connection_is_closed_after_the_timeout(server):
    with connect(server) as idle:
        status, body = status_and_body(read_until_closed(idle))
    assert status == 408 and body["detail"][0]["type"] == "header_timeout"


def test_a_head_longer_than_the_limit_is_answered_431_and_a_long_one_is_served(server):
    with connect(server) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Long: " + b"a" * (MAX_HEAD_BYTES // 2) + b"\r\n\r\n")
        status, _, body = read_answer(sock)
        assert status.startswith("HTTP/1.1 200") and body == b'{"status":"ok"}'
    with connect(server) as endless:
        endless.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Endless: ")
        for _ in range(2 * MAX_HEAD_BYTES // 1024):  # what follows the answer is read and dropped
            endless.sendall(b"a" * 1024)
        endless.shutdown(socket.SHUT_WR)
        status, body = status_and_body(read_until_closed(endless))
    assert status == 431 and body["detail"][0]["type"] == "header_too_large"

"""Slow and surplus clients against a real ``burden serve``, over raw sockets: half-sent heads and
bodies are ended after the timeout (a body still arriving after its answer is not a slow head, and
one that keeps arriving, each piece within the timeout and fast enough on average, is not cut, but
one that arrives a byte at a time is; test_body_timer.py has one whose every byte comes just before
the timeout), connections over the cap are
answered 503 at once, a head over the limit is answered 431 whatever the reads it comes in (and
only heads are counted), a request offering an upgrade other than a WebSocket's is served as
HTTP/1.1 without a warning, its body and the requests after it included, and a normal client is
served or told 503, never left hanging or refused by a descriptor shortage."""

from __future__ import annotations

import asyncio
import json
import os
import select
import signal
import socket
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import closing, contextmanager

import pytest
import uvloop

from burden.service.bench.server import running_server
from burden.service.connections import (
    BLANK_LINE,
    MAX_HEAD_BYTES,
    MIN_BODY_BYTES_PER_S,
    blank_line_end,
    guarded_protocol,
)
from tests.service.api_bodies import CORRECTION, dump_body
from tests.service.raw_http import answers_in, read_answer, read_head, read_until_closed, uvicorn_in_a_thread

CAP = 20
HALF_SENT = CAP + 10
HEAD_TIMEOUT_S = 2
"""The server's head (and body) timeout: far longer than opening the test's connections takes."""
SOCKET_TIMEOUT_S = 30
"""Only a hung server makes a read wait this long."""
GET_HEALTHZ = b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n"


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
            # the blank line that ends the head never comes
            sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n")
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
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nX-Long: " + b"a" * (MAX_HEAD_BYTES // 2)
                     + b"\r\n\r\n")
        status, _, body = read_answer(sock)
        assert status.startswith("HTTP/1.1 200") and body == b'{"status":"ok"}'
    with connect(server) as endless:
        endless.sendall(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nX-Endless: ")
        for _ in range(2 * MAX_HEAD_BYTES // 1024):  # what follows the answer is read and dropped
            endless.sendall(b"a" * 1024)
        endless.shutdown(socket.SHUT_WR)
        status, body = status_and_body(read_until_closed(endless))
    assert status == 431 and body["detail"][0]["type"] == "header_too_large"


@pytest.fixture(scope="module")
def patient(tmp_path_factory):
    """A server with the default head timeout, far longer than sending the tests' requests takes."""
    with running_server(tmp_path_factory.mktemp("heads")) as s:
        yield s


def head_of(size: int) -> bytes:
    """A ``GET /healthz`` head of exactly ``size`` bytes, a long header making up the size."""
    start, end = b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nX-Long: ", b"\r\n\r\n"
    return start + b"a" * (size - len(start) - len(end)) + end


PADDED = json.dumps(CORRECTION).encode() + (BLANK_LINE + b" " * 1020) * (2 * MAX_HEAD_BYTES // 1024)
"""A correction's body twice as long as the head limit, padded with white space and blank lines."""


def post_head(path: bytes, framing: bytes) -> bytes:
    """The head of a ``POST`` of JSON to ``path``, with the ``framing`` header lines."""
    return (b"POST " + path + b" HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n" + framing
            + BLANK_LINE)


def chunk(data: bytes) -> bytes:
    return b"%x\r\n" % len(data) + data + b"\r\n"


LAST_CHUNK = b"0\r\n\r\n"


def posted(body: bytes, chunked: bool = False, path: bytes = b"/v1/corrections") -> bytes:
    """A ``POST`` of ``body`` (to ``/v1/corrections`` unless told), with its length or chunked (in one chunk)."""
    if chunked:
        return post_head(path, b"Transfer-Encoding: chunked") + chunk(body) + LAST_CHUNK
    return post_head(path, b"Content-Length: %d" % len(body)) + body


def one_send(data: bytes) -> list[bytes]:
    return [data]


def kilobytes(data: bytes) -> list[bytes]:
    return [data[i:i + 1024] for i in range(0, len(data), 1024)]


def inside_blank_lines(data: bytes) -> list[bytes]:
    """Pieces that end between the two line ends of each blank line."""
    cuts, at = [0], data.find(BLANK_LINE)
    while at >= 0:
        cuts.append(at + 2)
        at = data.find(BLANK_LINE, at + len(BLANK_LINE))
    return [data[start:end] for start, end in zip(cuts, cuts[1:] + [len(data)])]


SENDS = pytest.mark.parametrize("pieces", [one_send, kilobytes, inside_blank_lines])


def send(sock: socket.socket, data: bytes, pieces):
    for piece in pieces(data):
        sock.sendall(piece)


def answered(sock: socket.socket) -> int:
    return int(read_answer(sock)[0].split()[1])


def answers_to_the_end(sock: socket.socket) -> list[str | int]:
    """The status of each answer until the server closes, and the error type of the last one."""
    answers = answers_in(read_until_closed(sock))
    return [status for status, _ in answers] + [json.loads(answers[-1][1])["detail"][0]["type"]]


def test_a_blank_line_is_found_across_two_reads():
    assert blank_line_end(b"", b"GET / HTTP/1.1\r\n\r\nbody") == 18
    assert [blank_line_end(b"ab\r", b"\n\r\nGET"), blank_line_end(b"b\r\n", b"\r\nGET"),
            blank_line_end(b"\r\n\r", b"\nGET")] == [3, 2, 1]
    assert blank_line_end(b"ab\r", b"\nxyz") == 4


@SENDS
def test_a_head_over_the_limit_is_answered_431_whatever_the_sends_and_one_at_it_is_served(patient, pieces):
    with connect(patient) as sock:
        send(sock, head_of(MAX_HEAD_BYTES), pieces)
        assert answered(sock) == 200
        send(sock, head_of(MAX_HEAD_BYTES + 1), pieces)
        assert answers_to_the_end(sock) == [431, "header_too_large"]


@SENDS
def test_pipelined_heads_are_counted_each_on_its_own_and_the_431_follows_their_answers(patient, pieces):
    with connect(patient) as sock:
        send(sock, GET_HEALTHZ + head_of(MAX_HEAD_BYTES) + GET_HEALTHZ + head_of(MAX_HEAD_BYTES + 1), pieces)
        assert answers_to_the_end(sock) == [200, 200, 200, 431, "header_too_large"]


@SENDS
def test_bodies_sent_with_the_heads_are_not_counted(patient, pieces):
    with connect(patient) as sock:
        send(sock, posted(PADDED) + posted(PADDED, chunked=True) + GET_HEALTHZ + head_of(MAX_HEAD_BYTES + 1),
             pieces)
        assert answers_to_the_end(sock) == [200, 200, 200, 431, "header_too_large"]


@SENDS
def test_the_body_of_a_request_answered_before_it_is_sent_is_not_counted(patient, pieces):
    with connect(patient) as sock:
        sock.sendall(b"POST /nowhere HTTP/1.1\r\nHost: localhost\r\nContent-Length: %d\r\n\r\n" % len(PADDED))
        assert answered(sock) == 404  # answered without reading the body
        send(sock, PADDED + GET_HEALTHZ, pieces)
        assert answered(sock) == 200


def test_what_follows_a_websocket_upgrade_in_the_same_read_is_not_parsed_as_requests(patient):
    upgrade = (b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
    with connect(patient) as sock:
        sock.sendall(upgrade + b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nX-Request-ID: after-the-upgrade\r\n\r\n")
        assert answers_in(read_until_closed(sock)) == [(403, b"")]  # no WebSocket route
    with connect(patient) as sock:  # a request that the one after the upgrade would have preceded
        sock.sendall(GET_HEALTHZ)
        assert answered(sock) == 200
    assert not [line for line in patient.log_lines() if line.get("request_id") == "after-the-upgrade"]


H2C_OFFER = b"Connection: Upgrade, HTTP2-Settings\r\nUpgrade: h2c\r\nHTTP2-Settings: AAMAAABkAARAAAAAAAIAAAAA\r\n"
"""The offer of an upgrade to HTTP/2 that ``curl --http2`` and Java's ``HttpClient`` send to ``http://``."""
LAST_GET = b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n"


def offering_h2c(request: bytes) -> bytes:
    line_end = request.index(b"\r\n") + 2
    return request[:line_end] + H2C_OFFER + request[line_end:]


def untimed(answers: list[tuple[int, bytes]]) -> list[tuple[int, dict]]:
    """Each answer's status and JSON body, without the seconds each stage of a computation took."""
    bodies = [json.loads(body) for _, body in answers]
    for stage in (stage for body in bodies for stage in body.get("diagnostics", {}).get("stages", [])):
        del stage["seconds"]
    return [(status, body) for (status, _), body in zip(answers, bodies)]


def served(server, data: bytes, pieces=one_send) -> list[tuple[int, dict]]:
    """The answers to ``data``, requests the last of which closes the connection, untimed."""
    with connect(server) as sock:
        send(sock, data, pieces)
        return untimed(answers_in(read_until_closed(sock)))


@SENDS
def test_a_request_pipelined_after_a_non_websocket_upgrade_is_served(patient, pieces):
    with connect(patient) as sock:
        send(sock, offering_h2c(GET_HEALTHZ) + b"GET /nowhere HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n",
             pieces)
        assert [status for status, _ in answers_in(read_until_closed(sock))] == [200, 404]


@SENDS
@pytest.mark.parametrize("chunked", [False, True], ids=["length", "chunked"])
@pytest.mark.parametrize("body", [json.dumps(CORRECTION).encode(), PADDED], ids=["correction", "padded"])
def test_the_body_of_a_request_offering_an_upgrade_is_read_as_without_the_offer(patient, pieces, body, chunked):
    plain = served(patient, posted(body, chunked) + LAST_GET, pieces)
    assert [status for status, _ in plain] == [200, 200]
    assert served(patient, offering_h2c(posted(body, chunked)) + LAST_GET, pieces) == plain


@pytest.mark.parametrize("chunked", [False, True], ids=["length", "chunked"])
def test_the_body_of_a_request_offering_an_upgrade_may_come_in_later_sends(patient, chunked):
    body = json.dumps(CORRECTION).encode()
    request = offering_h2c(posted(body, chunked))
    head_end = request.index(BLANK_LINE) + len(BLANK_LINE)
    with connect(patient) as sock:
        sock.sendall(request[:head_end].replace(b"Content-Type", b"Expect: 100-continue\r\nContent-Type"))
        assert read_head(sock)[0] == "HTTP/1.1 100 Continue"  # the head is read: the body comes in later reads
        sock.sendall(request[head_end:head_end + 100])
        sock.sendall(request[head_end + 100:] + LAST_GET)
        assert untimed(answers_in(read_until_closed(sock))) == served(patient, posted(body, chunked) + LAST_GET)


def test_a_request_offering_an_upgrade_is_refused_a_transfer_encoding_as_without_the_offer(patient):
    request = b"POST /v1/corrections HTTP/1.1\r\nHost: localhost\r\nTransfer-Encoding: gzip\r\n\r\n"
    answers = []
    for data in (request, offering_h2c(request)):
        with connect(patient) as sock:
            sock.sendall(data)
            answers.append(answers_in(read_until_closed(sock)))
    assert answers[0] == answers[1]
    [(status, body)] = answers[0]
    [item] = json.loads(body)["detail"]
    assert status == 400 and item["type"] == "bad_request" and item["reason"].startswith("Invalid HTTP request")
    assert served(patient, LAST_GET) == [(200, {"status": "ok"})]  # the refused requests' lines are logged by now
    assert not [line for line in patient.log_lines() if line.get("level") in ("error", "critical")]
    assert "Traceback" not in patient.log_path.read_text()


@pytest.mark.parametrize("request_line", [b"FOO / HTTP/1.1", b"GET /v1/d\xc3\xa9 HTTP/1.1", b"GET /a b HTTP/1.1"],
                         ids=["made-up method", "raw non-ASCII path", "space in the path"])
def test_a_request_that_is_not_http_is_answered_400_in_the_error_shape_after_the_one_before_it(server, request_line):
    with connect(server) as sock:
        sock.sendall(LAST_GET.replace(b"Connection: close\r\n", b"") + request_line + b"\r\nHost: localhost\r\n\r\n")
        answers = answers_in(read_until_closed(sock))
    assert [status for status, _ in answers] == [200, 400]
    [item] = json.loads(answers[1][1])["detail"]
    assert item["field"] == "connection" and item["type"] == "bad_request" and "request line" in item["reason"]


@pytest.mark.parametrize("framing, body", [
    (b"Content-Length: 10", b"0123456789"),
    (b"Transfer-Encoding: chunked", b"5\r\n01234\r\n5\r\n56789\r\n0\r\n\r\n"),
], ids=["length", "chunked"])
def test_a_body_sent_after_its_answer_to_an_upgrade_offer_restarts_the_head_timer(server, framing, body):
    with connect(server) as sock:
        sock.sendall(offering_h2c(b"POST /nowhere HTTP/1.1\r\nHost: localhost\r\n" + framing + b"\r\n\r\n"))
        assert read_answer(sock)[0].startswith("HTTP/1.1 404")  # answered before the body is read
        sock.sendall(body)
        status, answer = status_and_body(read_until_closed(sock))
    assert status == 408 and answer["detail"][0]["type"] == "header_timeout"


def test_a_request_offering_an_upgrade_is_served_without_a_warning_of_it(patient):
    body = json.dumps(CORRECTION).encode()
    assert [status for status, _ in served(patient, offering_h2c(posted(body)) + LAST_GET)] == [200, 200]
    assert "Unsupported upgrade request." not in patient.log_path.read_text()  # uvicorn's, logged before answering


GONE = (499, "client_disconnected")
STALLED = {
    "length": (b"Content-Length: 10000", b'{"a"', GONE),
    "chunked": (b"Transfer-Encoding: chunked", chunk(b'{"a"'), GONE),
    "upgrade-offer": (H2C_OFFER + b"Content-Length: 10000", b'{"a"', GONE),
    # The body limit reads it to drop it, and its 413 is the dropped answer.
    "over-the-limit": (b"Content-Length: 2000000", b'{"a"', (413, "body_too_large")),
}
"""The framing headers and the first bytes of bodies that stop arriving, and the status and kind
that the request's log line gives (the app's own answer, which is dropped)."""


@pytest.mark.parametrize("case", STALLED)
def test_a_body_that_stops_arriving_is_answered_408_and_the_app_sees_the_client_gone(server, case):
    framing, partial, (logged_status, logged_kind) = STALLED[case]
    with connect(server) as sock:
        sock.sendall(post_head(b"/v1/corrections", b"X-Request-ID: stalled-%s\r\n" % case.encode() + framing) + partial)
        status, answer = status_and_body(read_until_closed(sock))
    [item] = answer["detail"]
    assert status == 408 and item["field"] == "connection" and item["type"] == "body_timeout"
    assert "body stopped arriving" in item["reason"]
    assert f"{HEAD_TIMEOUT_S} s (BURDEN_HEADER_TIMEOUT_S)" in item["reason"]
    assert served(server, LAST_GET) == [(200, {"status": "ok"})]  # and the stalled request's line is logged by now
    lines = server.log_lines()
    [line] = [line for line in lines if line.get("request_id") == f"stalled-{case}"]
    assert (line["status"], line["refused"]["reason"]) == (logged_status, logged_kind)
    assert not [line for line in lines if line.get("level") in ("error", "critical")]
    assert "Traceback" not in server.log_path.read_text()


@pytest.mark.parametrize("framing, partial", [
    (b"Content-Length: 10", b"01234"),
    (b"Transfer-Encoding: chunked", chunk(b"01234")),
], ids=["length", "chunked"])
def test_a_body_that_stops_arriving_after_its_answer_is_closed(server, framing, partial):
    with connect(server) as sock:
        sock.sendall(post_head(b"/nowhere", framing))
        assert answered(sock) == 404  # answered before the body is read
        sock.sendall(partial)
        assert read_until_closed(sock) == b""
    assert served(server, LAST_GET) == [(200, {"status": "ok"})]


TRICKLE_S = 0.1
"""The pause after each piece of a slow body: a twentieth of the server's timeout."""
PIECES = 200
"""The pieces of spaces that pad a slow body: far more than are sent within the server's timeout."""
PIECE = b" " * (MIN_BODY_BYTES_PER_S // 2)
"""A piece of a slow body: sent every :data:`TRICKLE_S`, five times the slowest rate a body may arrive at."""


def slowly_posted(body: bytes, chunked: bool, path: bytes = b"/v1/corrections") -> tuple[bytes, Iterator[bytes]]:
    """The head of a ``POST`` of ``body`` padded with :data:`PIECES` pieces of spaces, and its body's pieces:
    ``body``, then a :data:`PIECE` each (a chunk each, then the last chunk)."""
    spaces = [PIECE] * PIECES
    if chunked:
        return post_head(path, b"Transfer-Encoding: chunked"), iter([*map(chunk, [body, *spaces]), LAST_CHUNK])
    return post_head(path, b"Content-Length: %d" % (len(body) + len(PIECE) * PIECES)), iter([body, *spaces])


def trickle(server, sock: socket.socket, pieces: Iterator[bytes]):
    """Send ``pieces`` one by one, :data:`TRICKLE_S` apart, until a connection opened before the first is
    answered its head timeout: so that they take longer than the timeout in all, each far within it."""
    with connect(server) as clock:
        for piece in pieces:
            sock.sendall(piece)
            if select.select([clock], [], [], TRICKLE_S)[0]:
                assert status_and_body(read_until_closed(clock))[0] == 408
                return
    raise AssertionError("the pieces ran out before the head timeout")


@pytest.mark.parametrize("chunked", [False, True], ids=["length", "chunked"])
def test_a_body_that_keeps_arriving_fast_enough_is_read_however_long_it_takes(server, chunked):
    body = json.dumps(CORRECTION).encode()
    head, pieces = slowly_posted(body, chunked)
    with connect(server) as sock:
        sock.sendall(head)
        trickle(server, sock, pieces)
        sock.sendall(b"".join(pieces) + LAST_GET)
        answers = untimed(answers_in(read_until_closed(sock)))
    assert answers == served(server, posted(body, chunked) + LAST_GET)
    assert [status for status, _ in answers] == [200, 200]


@pytest.mark.parametrize("chunked", [False, True], ids=["length", "chunked"])
def test_a_body_that_keeps_arriving_after_its_answer_is_not_a_slow_head(server, chunked):
    head, pieces = slowly_posted(b"{}", chunked, b"/nowhere")
    with connect(server) as sock:
        sock.sendall(head)
        assert answered(sock) == 404  # answered before the body is read
        trickle(server, sock, pieces)
        sock.sendall(b"".join(pieces) + LAST_GET)
        assert untimed(answers_in(read_until_closed(sock))) == [(200, {"status": "ok"})]


def test_a_pipelined_body_is_not_timed_while_the_answers_before_it_are_awaited(server):
    """The dump before it waits for the log's write lock, held here for twice the timeout: uvicorn reads
    nothing meanwhile, and the body's first bytes sent with its head wait unread, no fault of the client's."""
    body = json.dumps(CORRECTION).encode()
    head, pieces = slowly_posted(body, chunked=False)
    with closing(sqlite3.connect(server.db_path, isolation_level=None)) as log, connect(server) as sock:
        log.execute("BEGIN IMMEDIATE")
        sock.sendall(posted(json.dumps(dump_body("pipelined-1")).encode(), path=b"/v1/dumps") + head + next(pieces))
        for _ in range(2):  # two timeouts in a row: the body's timer, started before the first, runs out meanwhile
            with connect(server) as clock:
                assert status_and_body(read_until_closed(clock))[0] == 408
        log.execute("ROLLBACK")
        assert answered(sock) == 201
        sock.sendall(b"".join(pieces) + LAST_GET)
        assert [status for status, _ in answers_in(read_until_closed(sock))] == [200, 200]


SLOW_BYTE_S = HEAD_TIMEOUT_S / 8
"""The pause after each byte of a body sent a byte at a time: an eighth of the server's timeout,
so that the second byte comes within a timeout of the first however the machine stalls, short of 7/8 of
a timeout, and the body is cut for its rate, not for a pause (at half the timeout, a stall of 1 s did it)."""
SLOW_BYTES = 40
"""The bytes of such a body sent at most: they take five times as long as it may (the timeout, and
a fraction of a second for the few bytes)."""


def send_a_byte_at_a_time(sock: socket.socket, data: bytes) -> int:
    """Send ``data`` a byte at a time, :data:`SLOW_BYTE_S` apart, until the server answers or closes
    (or :data:`SLOW_BYTES` are sent); how many were sent."""
    for sent in range(1, SLOW_BYTES + 1):
        sock.sendall(data[sent - 1:sent])
        if select.select([sock], [], [], SLOW_BYTE_S)[0]:
            return sent
    return SLOW_BYTES


@pytest.mark.parametrize("chunked", [False, True], ids=["length", "chunked"])
def test_a_body_sent_a_byte_at_a_time_is_answered_408_for_its_rate(server, chunked):
    framing, body = (b"Transfer-Encoding: chunked", chunk(b" " * 100)) if chunked else (b"Content-Length: 100", b" ")
    with connect(server) as sock:
        sock.sendall(post_head(b"/v1/corrections", framing))
        sent = send_a_byte_at_a_time(sock, body * 100)
        status, answer = status_and_body(read_until_closed(sock))
    [item] = answer["detail"]
    assert sent < SLOW_BYTES and status == 408 and item["type"] == "body_timeout"
    assert "arrives too slowly" in item["reason"] and "BURDEN_HEADER_TIMEOUT_S" in item["reason"]
    assert f"1 s more for each {MIN_BODY_BYTES_PER_S} bytes" in item["reason"]


def test_a_body_sent_a_byte_at_a_time_after_its_answer_is_closed(server):
    with connect(server) as sock:
        sock.sendall(post_head(b"/nowhere", b"Content-Length: 100"))
        assert answered(sock) == 404  # answered before the body is read
        sent = send_a_byte_at_a_time(sock, b" " * 100)
        assert sent < SLOW_BYTES and read_until_closed(sock) == b""


def test_a_body_let_go_before_its_timer_runs_out_again_has_a_whole_timeout_more(server):
    """The body's timer runs out while a dump before it waits for the log's write lock, the lock is let
    go half a timeout before the timer runs out again, and the rest of the body comes after that: the
    body is given a whole timeout more, not ended for having had no byte for two timeouts.

    The server's own timers order the steps, not the test's sleep: the /healthz before the dump is
    answered once the body's first bytes are read, so a connection opened then is answered its 408
    just after the body's first run-out, and one opened then just after the second. The rest of the
    body, sent then, has all of the second's timeout to arrive in (it had half, with a connection
    opened half a timeout after the body)."""
    body = json.dumps(CORRECTION).encode()
    dump = posted(json.dumps(dump_body("let-go-1")).encode(), path=b"/v1/dumps")
    with closing(sqlite3.connect(server.db_path, isolation_level=None)) as log, connect(server) as sock:
        log.execute("BEGIN IMMEDIATE")
        sock.sendall(GET_HEALTHZ + dump + posted(body)[:-10])
        assert answered(sock) == 200  # and the body's timer is running
        with connect(server) as past_the_first:
            assert status_and_body(read_until_closed(past_the_first))[0] == 408
        with connect(server) as past_the_second:
            time.sleep(HEAD_TIMEOUT_S / 2)  # the let-go halfway to the second run-out (later, it would prove less)
            log.execute("ROLLBACK")
            assert answered(sock) == 201  # and the body is let go
            assert status_and_body(read_until_closed(past_the_second))[0] == 408
        sock.sendall(body[-10:] + LAST_GET)
        assert [status for status, _ in answers_in(read_until_closed(sock))] == [200, 200]


READ_ALLOWED = threading.Event()


async def reads_when_allowed(scope, receive, send):
    """An app that reads its request's body only once :data:`READ_ALLOWED` is set (an app that
    checks something slow first, say), and answers how many bytes it read."""
    while not READ_ALLOWED.is_set():
        await asyncio.sleep(0.01)
    body, more = b"", True
    while more:
        message = await receive()
        body, more = body + message.get("body", b""), message.get("more_body", False)
    answer = b"%d" % len(body)
    await send({"type": "http.response.start", "status": 200, "headers": [(b"content-length", b"%d" % len(answer))]})
    await send({"type": "http.response.body", "body": answer})


@contextmanager
def continued(timeout_s: float, length: int, wait_s: float) -> Iterator[socket.socket]:
    """A connection to a server of :func:`reads_when_allowed` (body timeout ``timeout_s``) that has sent
    the head of a ``length``-byte body with ``Expect: 100-continue``, had no answer for ``wait_s``, and
    then, the app let read, the ``100 Continue``."""
    READ_ALLOWED.clear()
    with uvicorn_in_a_thread(reads_when_allowed, http=guarded_protocol(timeout_s, 10), lifespan="off") as port, \
            socket.create_connection(("127.0.0.1", port), timeout=SOCKET_TIMEOUT_S) as sock:
        sock.sendall(b"POST / HTTP/1.1\r\nHost: localhost\r\nExpect: 100-continue\r\nContent-Length: %d\r\n\r\n"
                     % length)
        try:
            assert not select.select([sock], [], [], wait_s)[0]  # no 408
        finally:
            READ_ALLOWED.set()  # else the app waits for ever, and uvicorn's shutdown for the app
        assert read_head(sock)[0] == "HTTP/1.1 100 Continue"
        yield sock


def test_a_body_is_not_timed_while_its_client_waits_for_the_100_continue_the_app_has_yet_to_ask_for():
    """Let go between two of the timer's run-outs, the body has from the let-go to a timeout after the
    next run-out to arrive in: at least a timeout (2 s; with 1 s, a stall of 1 s could cut it)."""
    with continued(timeout_s=2.0, length=5, wait_s=5.0) as sock:  # two and a half timeouts
        sock.sendall(b"12345")
        status, _, answer = read_answer(sock)
    assert status.startswith("HTTP/1.1 200") and answer == b"5"


@pytest.mark.parametrize("framing, found", [
    (b"Content-Length: 2\r\nContent-Length: 3", "Duplicate Content-Length"),
    (b"Content-Length: 2\r\nTransfer-Encoding: chunked", "Transfer-Encoding can't be present with Content-Length"),
    (b"Content-Length: -1", "Invalid character in Content-Length"),
    (b"Content-Length: 99999999999999999999999", "Content-Length overflow"),
    (b"Transfer-Encoding: chunked\r\n\r\nzz", "Invalid character in chunk size"),
    (b"Transfer-Encoding: chunked\r\n\r\nffffffffffffffffff", "Chunk size overflow"),
], ids=["two-lengths", "length-and-chunked", "negative-length", "huge-length", "bad-chunk-size", "huge-chunk-size"])
def test_a_body_framing_the_parser_refuses_is_answered_400_saying_what_it_found(server, framing, found):
    with connect(server) as sock:
        sock.sendall(post_head(b"/v1/corrections", framing) + b"\r\n{}\r\n")
        [(status, body)] = answers_in(read_until_closed(sock))
    [item] = json.loads(body)["detail"]
    assert status == 400 and item["type"] == "bad_request"
    assert item["reason"].startswith(f"Invalid HTTP request received: {found}. It is not HTTP/1.1")
    assert served(server, LAST_GET) == [(200, {"status": "ok"})]
    assert "Traceback" not in server.log_path.read_text()


def sent_then_half_closed(server, data: bytes) -> list[tuple[int, bytes]]:
    """The answers to ``data`` from a client that closes its sending side after it (``nc -N``), until
    the server closes."""
    with connect(server) as sock:
        sock.sendall(data)
        sock.shutdown(socket.SHUT_WR)
        return answers_in(read_until_closed(sock))


def test_what_a_client_sent_whole_before_closing_its_sending_side_is_answered(server):
    dump = posted(json.dumps(dump_body("half-closed-1")).encode(), path=b"/v1/dumps")
    answers = sent_then_half_closed(server, dump + GET_HEALTHZ)
    assert [status for status, _ in answers] == [201, 200]  # the dump is logged, and the client told so
    assert json.loads(answers[0][1])["dump_id"] == "half-closed-1"
    assert sent_then_half_closed(server, b"") == []  # nothing sent: closed, nothing said


@pytest.mark.parametrize("data, where", [
    (post_head(b"/v1/corrections", b"Content-Length: 100") + b'{"a"', "before the request body ended"),
    (post_head(b"/v1/corrections", b"Transfer-Encoding: chunked") + chunk(b'{"a"'), "before the request body ended"),
    (b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n", "within a request head"),
], ids=["length", "chunked", "head"])
def test_a_request_left_half_sent_by_a_client_closing_its_sending_side_is_answered_400(server, data, where):
    [(status, body)] = sent_then_half_closed(server, data)
    [item] = json.loads(body)["detail"]
    assert status == 400 and item["type"] == "incomplete_request" and where in item["reason"]
    assert served(server, LAST_GET) == [(200, {"status": "ok"})]
    assert "Traceback" not in server.log_path.read_text()


@pytest.mark.parametrize("refused, kind", [
    (posted(json.dumps(CORRECTION).encode())[:-3], "incomplete_request"),
    (post_head(b"/v1/corrections", b"Transfer-Encoding: chunked") + b"zz\r\n", "bad_request"),
], ids=["half-sent-then-half-closed", "bad-chunk-size"])
def test_a_pipelined_request_refused_while_the_one_before_it_runs_is_answered_after_it(server, refused, kind):
    """The dump before it waits for the log's write lock: its 201 comes first, then the refusal of the
    request behind it (which was written at once, in the dump's place, with the dump logged)."""
    dump_id = f"behind-{kind}"
    with closing(sqlite3.connect(server.db_path, isolation_level=None)) as log, connect(server) as sock:
        log.execute("BEGIN IMMEDIATE")
        sock.sendall(posted(json.dumps(dump_body(dump_id)).encode(), path=b"/v1/dumps") + refused)
        if kind == "incomplete_request":
            sock.shutdown(socket.SHUT_WR)
        assert not select.select([sock], [], [], HEAD_TIMEOUT_S / 2)[0]  # nothing while the dump waits
        log.execute("ROLLBACK")
        answers = answers_in(read_until_closed(sock))
    assert [status for status, _ in answers] == [201, 400]
    assert json.loads(answers[0][1])["dump_id"] == dump_id
    assert json.loads(answers[1][1])["detail"][0]["type"] == kind
    with closing(sqlite3.connect(server.db_path)) as log:
        assert log.execute("SELECT count(*) FROM dumps WHERE dump_id = ?", (dump_id,)).fetchone() == (1,)
    assert "Traceback" not in server.log_path.read_text()


def test_a_body_let_go_after_its_timer_ran_out_is_counted_from_the_let_go():
    """The timer runs out once while the client waits for its 100 Continue; the app asks for the body
    near the end of the next timeout, and the body comes in two sends a third of a timeout apart: its
    rate is counted from the let-go (it was counted from the first run-out: 408 'arrives too slowly').

    To be served, the second send must come within a timeout of the first; to be cut by a count from
    the run-out, more than a tenth of a timeout after it (when a timeout from the run-out ends): with a
    3 s timeout, 2 s and 0.7 s to spare (with 2 s and the sends half a timeout apart, 1 s and 0.8 s).
    test_body_timer.py has the same under a clock that the test moves."""
    timeout_s = 3.0
    with continued(timeout_s, length=200, wait_s=1.9 * timeout_s) as sock:  # the timer ran out at 1 timeout
        sock.sendall(b"x" * 100)
        time.sleep(timeout_s / 3)
        sock.sendall(b"x" * 100)
        status, _, answer = read_answer(sock)
    assert status.startswith("HTTP/1.1 200") and answer == b"200"


@contextmanager
def stalled(server, seconds: float):
    """The server's process stopped (SIGSTOP) for ``seconds``, the block run meanwhile, then let go on."""
    os.kill(server.process.pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
        yield
    finally:
        os.kill(server.process.pid, signal.SIGCONT)


STALL_S = 1.5 * HEAD_TIMEOUT_S
"""A stall of the server's process longer than its timeout."""


def test_a_head_completed_while_the_server_stalled_is_read_before_its_timer_acts(server):
    """The event loop reads what arrived while it stood still before it runs the timers that came due
    meanwhile (:func:`test_the_event_loop_reads_before_it_runs_timers_that_came_due_while_it_was_busy`):
    a stall longer than the timeout does not refuse a head whose end arrived in time."""
    with connect(server) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\n")
        with stalled(server, STALL_S):
            sock.sendall(b"Host: localhost\r\nConnection: close\r\n\r\n")
        assert untimed(answers_in(read_until_closed(sock))) == [(200, {"status": "ok"})]


def test_a_body_sent_while_the_server_stalled_is_read_before_its_timer_acts(server):
    """As for a head: a stall longer than the timeout does not end a body that arrived in time."""
    body = json.dumps(CORRECTION).encode()
    with connect(server) as sock:
        sock.sendall(GET_HEALTHZ + post_head(b"/v1/corrections", b"Content-Length: %d" % len(body)))
        assert answered(sock) == 200  # and the POST's head is read: its body's timer runs
        with stalled(server, STALL_S):
            sock.sendall(body + LAST_GET)
        answers = untimed(answers_in(read_until_closed(sock)))
    assert answers == served(server, posted(body) + LAST_GET)


def reads_and_timers(loop: asyncio.AbstractEventLoop) -> list[str]:
    """What ``loop`` runs first after a callback that holds it for 1 s, bytes sent to it at the hold's start:
    the read of them, or a timer that came due half a second into the hold."""
    ours, theirs = socket.socketpair()
    ran: list[str] = []

    class Noting(asyncio.Protocol):
        def data_received(self, data: bytes):
            ran.append("read")

    def hold():
        theirs.sendall(b"x")
        time.sleep(1.0)

    async def main():
        transport, _ = await loop.connect_accepted_socket(Noting, ours)
        loop.call_later(0.5, ran.append, "timer")
        loop.call_soon(hold)
        while len(ran) < 2:
            await asyncio.sleep(0.05)
        transport.close()

    try:
        loop.run_until_complete(asyncio.wait_for(main(), SOCKET_TIMEOUT_S))
    finally:
        loop.close()
        theirs.close()
    return ran


@pytest.mark.parametrize("new_loop", [uvloop.new_event_loop, asyncio.new_event_loop], ids=["uvloop", "asyncio"])
def test_the_event_loop_reads_before_it_runs_timers_that_came_due_while_it_was_busy(new_loop):
    """What the timers of :class:`GuardedProtocol` rely on first to refuse no client for the server's own
    busy loop (uvicorn runs on uvloop where it is installed, as here, else on asyncio's loop). After a stop
    of the process uvloop may still run a timer first: the timers then find the client's bytes waiting
    unread and wait for their read (``LATE_READ_S``; tests/service/test_body_timer.py)."""
    assert reads_and_timers(new_loop()) == ["read", "timer"]

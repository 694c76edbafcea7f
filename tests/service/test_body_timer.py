"""The body timer of :class:`burden.service.connections.GuardedProtocol`, on the protocol fed by hand
under a clock the test moves: no socket, no running loop, so no test here depends on the machine's
speed. What a body may take, from which read, and what a body let go after the timer found it held
back is given; tests/service/test_api_slow_clients.py has the same against a real ``burden serve``."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from uvicorn.config import Config
from uvicorn.server import ServerState

from burden.service.connections import LATE_READ_S, MIN_BODY_BYTES_PER_S, GuardedProtocol
from tests.service.raw_http import no_app

TIMEOUT_S = 2.0
"""The protocol's head and body timeout."""


class HandClock(asyncio.SelectorEventLoop):
    """An event loop whose clock stands still until the test moves it."""

    def __init__(self):
        super().__init__()
        self.now = 0.0

    def time(self) -> float:
        return self.now


class CrawlingClock(HandClock):
    """An event loop whose clock moves on 10 ms each time it is read: a server too busy to parse a
    request in less time than its body's few bytes may take at the slowest rate."""

    def time(self) -> float:
        self.now += 0.01
        return self.now


class UnhurriedTransport(asyncio.Transport):
    """A transport that keeps what is written, with no socket to read or close: the protocol's timers are
    all that moves."""

    def __init__(self):
        super().__init__()
        self.protocol, self.written, self.ended = None, [], False

    def is_closing(self) -> bool:
        return False

    def get_protocol(self):
        return self.protocol

    def write(self, data: bytes):
        self.written.append(data)

    def write_eof(self):
        self.ended = True

    def pause_reading(self):
        """Nothing is read here but what the test hands the protocol."""

    def resume_reading(self):
        """As :meth:`pause_reading`."""

    def close(self):
        """No socket to close."""


@contextmanager
def fed_by_hand(loop: HandClock, transport: UnhurriedTransport | None = None
                ) -> Iterator[tuple[GuardedProtocol, UnhurriedTransport]]:
    """A :class:`GuardedProtocol` with a :data:`TIMEOUT_S` timeout on ``loop``, which is never run,
    connected to ``transport`` (a new :class:`UnhurriedTransport` by default): the test feeds it and runs
    its timers. The apps' tasks it starts are cancelled after the block, and the loop closed."""
    transport = transport or UnhurriedTransport()
    protocol = GuardedProtocol(Config(no_app), ServerState(), {}, _loop=loop, header_timeout=TIMEOUT_S,
                               max_connections=1)
    transport.protocol = protocol
    try:
        protocol.connection_made(transport)
        yield protocol, transport
    finally:
        protocol.connection_lost(None)
        tasks = asyncio.all_tasks(loop)
        for task in tasks:
            task.cancel()
        if tasks:  # gather() of nothing would take another loop's future
            loop.run_until_complete(asyncio.gather(*tasks, return_exceptions=True))
        loop.close()


def timer_runs_out(protocol: GuardedProtocol):
    """Move the protocol's :class:`HandClock` on to when its body timer is due, and run the timer there,
    as the loop would."""
    assert protocol.head_bytes is None  # a body is due: the timer is the body's (never both)
    timer, protocol.loop.now = protocol.timer, protocol.timer.when()
    timer.cancel()
    protocol._body_timed_out()


def post_head(length: int) -> bytes:
    return b"POST /v1/corrections HTTP/1.1\r\nHost: localhost\r\nContent-Length: %d\r\n\r\n" % length


PIPELINED = b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n" + post_head(300)
"""A request, and one pipelined after it whose body is held back until the first one's answer ends
(which :meth:`GuardedProtocol.on_response_complete`, uvicorn's callback for it, says here)."""


def test_a_body_that_shares_its_heads_read_is_timed_for_a_pause_however_slow_the_parse():
    """Its pause and its rate are both counted from the read's start: a body that stops arriving there is
    always 'stopped arriving', never 'too slow' (the rate was counted from the head's parse and the pause
    from the read's end: a read parsed in more than 1 ms ran out for its 4 bytes' rate; CI saw it)."""
    with fed_by_hand(CrawlingClock()) as (protocol, transport):
        protocol.data_received(post_head(100) + b'{"a"')
        assert not protocol.body_too_slow and protocol.timer.when() == protocol.body_since + TIMEOUT_S
    assert transport.written == []


def test_a_body_sent_a_byte_just_before_each_pause_runs_out_is_cut_a_timeout_after_its_head():
    """Each byte comes just within a timeout of the one before; the body may take a timeout from its
    head's read and 1/4096 s a byte more, so the second byte never comes: the connection is held for
    one timeout, not two (a rate counted from the first byte would give one for it and one from it)."""
    with fed_by_hand(HandClock()) as (protocol, transport):
        protocol.data_received(post_head(100))
        sent_at = 0.0
        while sent_at + 0.999 * TIMEOUT_S < protocol.timer.when():
            sent_at += 0.999 * TIMEOUT_S
            protocol.loop.now = sent_at
            protocol.data_received(b" ")
        timer_runs_out(protocol)
        assert protocol.loop.now == TIMEOUT_S + 1 / MIN_BODY_BYTES_PER_S
    [answer] = transport.written
    assert answer.startswith(b"HTTP/1.1 408 ") and b"arrives too slowly: 1 bytes in 2.0 s" in answer
    assert transport.ended


def test_a_body_let_go_between_two_run_outs_of_its_timer_has_a_whole_timeout_from_the_second():
    """When the timer runs out the second time the body has had no byte for two timeouts, but it was
    held back for the first of them, and let go only since: it is given a whole timeout more, not ended."""
    with fed_by_hand(HandClock()) as (protocol, transport):
        protocol.data_received(PIPELINED + b"x" * 100)
        timer_runs_out(protocol)
        assert (protocol.loop.now, protocol.timer.when(), protocol.body_held) == (2.0, 4.0, True)
        protocol.loop.now = 3.0
        protocol.on_response_complete()
        timer_runs_out(protocol)
        assert (protocol.timer.when(), protocol.body_held) == (6.0, False)
    assert transport.written == []


def test_a_body_let_go_after_its_timer_ran_out_has_its_rate_counted_from_its_first_read_since():
    """Let go near the end of the timeout after the timer found it held back, the body comes in two reads
    a second apart: it may take a timeout, and 1/4096 s more for each of its bytes, from the first of
    them, that read's bytes included (its rate was counted from the run-out, then without them)."""
    with fed_by_hand(HandClock()) as (protocol, transport):
        protocol.data_received(PIPELINED)
        timer_runs_out(protocol)
        protocol.loop.now = 3.9
        protocol.on_response_complete()
        protocol.data_received(b"x" * 100)
        protocol.loop.now = 4.9
        protocol.data_received(b"x" * 100)
        assert protocol.body_too_slow
        assert protocol.timer.when() == pytest.approx(3.9 + TIMEOUT_S + 200 / MIN_BODY_BYTES_PER_S, abs=1e-12)
    assert transport.written == []


class TransportWithBytesWaiting(UnhurriedTransport):
    """An :class:`UnhurriedTransport` whose socket holds bytes the client sent that no read has taken
    yet: what the protocol finds after its process stood still (a stop, a burst of work)."""

    def __init__(self, waiting: bytes):
        super().__init__()
        self.ours, self.theirs = socket.socketpair()
        self.theirs.sendall(waiting)

    def get_extra_info(self, name, default=None):
        return self.ours if name == "socket" else default

    def read_them(self) -> bytes:
        return self.ours.recv(65536)


@pytest.mark.parametrize("due", ["head", "body"])
def test_a_timer_that_runs_out_with_bytes_waiting_unread_waits_once_for_their_read(due):
    """The server, not the client, was late: the timer waits LATE_READ_S for the loop to read them
    (uvloop may run a timer that came due during a stop before the read; CI saw a 408 for a body that
    arrived in time). Once read, the body ends in time; a second run-out with nothing read acts."""
    transport = TransportWithBytesWaiting(b"x" * 100)
    with fed_by_hand(HandClock(), transport) as (protocol, _):
        if due == "body":
            protocol.data_received(post_head(100))
        ran_out = protocol._body_timed_out if due == "body" else protocol._head_timed_out
        protocol.loop.now = protocol.timer.when()
        protocol.timer.cancel()
        ran_out()
        assert transport.written == [] and protocol.timer.when() == protocol.loop.now + LATE_READ_S
        if due == "body":
            protocol.data_received(transport.read_them())  # the late read: the body is whole, in time
            assert protocol.head_bytes == 0 and transport.written == []
        else:
            assert transport.read_them()  # read, and no head in them: the second run-out refuses
            protocol.loop.now = protocol.timer.when()
            protocol.timer.cancel()
            ran_out()
            [answer] = transport.written
            assert answer.startswith(b"HTTP/1.1 408 ") and b"no whole request head" in answer
    transport.ours.close()
    transport.theirs.close()

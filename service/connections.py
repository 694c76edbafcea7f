"""Slow and surplus clients: uvicorn's httptools protocol with request-head and body timeouts and a connection cap.

uvicorn bounds the time between requests on a kept connection (``timeout_keep_alive``), but
neither the time a client may take to send a request head or body nor, with httptools, a head's
size: a connection that sends half a request holds a file descriptor for ever, enough of them
exhaust the process's descriptors so that no client is served, and an endless head fills the
memory. Here:

- a connection that has not sent a whole request head ``header_timeout`` seconds after it was
  opened, or after its last answer and the end of that request's body, is answered 408 and closed
  (a connection waiting for its answer is left alone);
- a request whose body is due, answered already or not, and of which no byte arrives for
  ``header_timeout`` seconds, or which arrives slower than :data:`MIN_BODY_BYTES_PER_S` (it may
  take ``header_timeout`` seconds from the read that ended its head and one more for each
  :data:`MIN_BODY_BYTES_PER_S` bytes that arrived), is ended: answered 408 and closed if its
  answer has not begun, else closed, the app seeing the client gone. So a client that sends a
  byte just before each timeout holds its connection for one timeout, not for ever. A body is
  timed only while it is read: not while a pipelined request waits for the answers before its
  own, nor while uvicorn holds what it read until the app takes it, nor while the client waits for
  the ``100 Continue`` that the app's first read sends; it then has a whole timeout again, and its
  bytes are counted afresh, from the first time it is seen let go (its first read since the timer
  found it held back, that read's bytes included, or the timer's next run-out if that comes first);
- a request head longer than :data:`MAX_HEAD_BYTES` is answered 431 and closed, after the
  answers to the requests before it on the connection (pipelined ones), and a request the parser
  cannot read is answered 400 in the service's error shape (uvicorn's is plain text);
- a request that offers an ``Upgrade`` other than a WebSocket's is served as HTTP/1.1, body
  included (llhttp, httptools' parser, would skip it, taking what follows the head for the other
  protocol), and without uvicorn's warning of an unsupported upgrade: RFC 9110 (section 7.8) lets
  a server ignore an upgrade;
- a client that closes its sending side has the requests it sent whole answered before the
  connection is closed, and one it left half-sent answered 400;
- a connection beyond ``max_connections`` open ones is answered 503 with ``Retry-After`` as
  soon as it is accepted and closed, so that descriptors stay below the cap (keep the cap under
  the process's descriptor limit, systemd's ``LimitNOFILE``, with room for the database's).

A timer that runs out while bytes of the client wait unread in the kernel waits
:data:`LATE_READ_S` more, once, for the loop to read them: the server was late (its process stood
still longer than the timeout, under a stop or a burst of work), not the client. Which of a read and
a timer that both came due the loop runs first is the loop's choice, and uvloop's is not always the
read.

Each answer is followed by a lingering close: the sending side is shut, what the client still
sends is read and dropped until it closes or :data:`LINGER_S` passes. Closing at once with
unread data would send a reset, and the client's TCP stack would then drop the answer unread.

uvicorn's own ``limit_concurrency`` would answer a 503 only once a request head is complete,
which half-sent requests never are.
"""

from __future__ import annotations

import asyncio
import fcntl
import functools
import json
import struct
import sys
import termios
from types import SimpleNamespace

import httptools
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

RETRY_AFTER_S = 1
LINGER_S = 2.0
LATE_READ_S = 0.05
"""How long a timer that ran out with the client's bytes waiting unread waits, once, for them to be read [s]."""
MAX_HEAD_BYTES = 64 * 1024
"""The longest request head read [bytes]: from the end of the previous request on the connection
(or its opening) to the blank line that ends the head, whatever the reads it came in (h11,
uvicorn's other protocol, keeps heads to 16 KiB by default)."""
BLANK_LINE = b"\r\n\r\n"
"""What ends a request head (llhttp, httptools' parser, wants CRLF line ends) and a chunked body."""
FRAMING = (b"content-length", b"transfer-encoding")
"""The headers that say where a request's body ends."""
MIN_BODY_BYTES_PER_S = 4096
"""The slowest a request body may arrive on average, past its first ``header_timeout`` seconds
[bytes/s]: a 1 MiB body (the default ``BURDEN_MAX_BODY_BYTES``) may take 256 s more than the
timeout, a dump's few kB about a second more."""


def raw_answer(status: int, phrase: str, reason: str, type_: str, headers: dict[str, str]) -> bytes:
    """A whole HTTP/1.1 answer in the service's error shape, for a connection with no request on it or a
    request that the app does not answer."""
    body = json.dumps({"detail": [{"field": "connection", "reason": reason, "type": type_}],
                       "request_id": None}).encode()
    lines = [f"HTTP/1.1 {status} {phrase}", "Content-Type: application/json", f"Content-Length: {len(body)}",
             "Connection: close", *(f"{k}: {v}" for k, v in headers.items())]
    return ("\r\n".join(lines) + "\r\n\r\n").encode() + body


def incomplete_request(where: str) -> bytes:
    return raw_answer(400, "Bad Request", f"the client closed its sending side {where}", "incomplete_request", {})


def blank_line_end(before: bytes, data: bytes) -> int:
    """Where in ``data`` its first blank line ends (one begun in the ``before`` bytes included), else its length."""
    joined = (before + data[:3]).find(BLANK_LINE)
    if joined >= 0:
        return joined + len(BLANK_LINE) - len(before)
    at = data.find(BLANK_LINE)
    return len(data) if at < 0 else at + len(BLANK_LINE)


def declared_length(headers: list[tuple[bytes, bytes]]) -> int | None:
    """A request's ``Content-Length`` (llhttp has refused a malformed or repeated one), or ``None``."""
    return next((int(value) for name, value in headers if name == b"content-length"), None)


def framing_of(headers: list[tuple[bytes, bytes]]) -> bytes:
    """A request's ``Content-Length`` and ``Transfer-Encoding`` header lines."""
    return b"".join(name + b": " + value + b"\r\n" for name, value in headers if name in FRAMING)


def innermost_parser_error(error: BaseException | None) -> httptools.HttpParserError | None:
    """The parser's error that ``error`` is, or that it comes of: an error of the parser that reads an
    ignored upgrade's body, raised in a callback of the head's parser, comes out of that one as a
    "User callback error"."""
    if not isinstance(error, httptools.HttpParserError):
        return None
    return innermost_parser_error(error.__context__) or error


def body_parser(framing: bytes, on_body, on_message_complete) -> httptools.HttpRequestParser:
    """A parser for the body alone of a request whose head another parser read: fed a head with the
    request's ``framing`` first, so that it reads the body as llhttp reads any (and refuses what
    llhttp refuses, a ``Transfer-Encoding`` that does not end in ``chunked``, say)."""
    parser = httptools.HttpRequestParser(SimpleNamespace(on_body=on_body, on_message_complete=on_message_complete))
    parser.feed_data(b"POST / HTTP/1.1\r\n" + framing + b"\r\n")
    return parser


class GuardedProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol, with the head and body timeouts, the head size limit and the
    connection cap of this module.

    The head timer runs from the connection's opening, and from each answer that leaves no
    pipelined request waiting (or from its request's end, for an answer sent before its body
    ended), until a request head is complete. The body timer runs from the start of the read that
    ends a head whose request does not end with it, and again from the start of each read, until
    the request's end, and runs out at the latest when the body's bytes, counted from that first
    read, fall behind :data:`MIN_BODY_BYTES_PER_S`. A head's
    bytes are counted by feeding the parser in pieces that end wherever a head or a body may end
    (after each blank line, at the end of a body of known length): so the body that shares a read
    with its head is not counted, a pipelined request's head is counted on its own, and the parser
    never reads more of a head than :data:`MAX_HEAD_BYTES`. The head of a request with an
    ``Upgrade`` other than a WebSocket's thus ends its piece, its body is read by a
    :func:`body_parser` (llhttp ends such a request at its head), and the requests after it are
    parsed as HTTP, as uvicorn's h11 protocol does (its httptools protocol reads no body and drops
    the rest of that read; docs/service.md has why not). A chunked body ends after a blank line, so
    at the end of a piece: nothing after it reaches the body's parser.
    """

    def __init__(self, *args, header_timeout: float, max_connections: int, **kwargs):
        super().__init__(*args, **kwargs)
        self.header_timeout, self.max_connections = header_timeout, max_connections
        self.timer: asyncio.TimerHandle | None = None
        """The head timer or the body timer: never both, a body being due only once its head is read."""
        self.late_read_awaited = False
        """Whether the timer running now was set again for bytes that waited unread (:data:`LATE_READ_S`)."""
        self.body_held = False
        """Whether the due body was held back when its timer last ran out."""
        self.read_at = 0.0
        """When the last read began (loop time): the one being parsed, while it is. A body's pause and
        rate are counted from its reads' starts, so that the time a read takes to parse counts for
        neither (a body read with its head could run out for its rate before its pause)."""
        self.body_since, self.body_received = 0.0, 0
        """When the due body's bytes began to be counted (loop time: the read that ended its head, or
        that found it let go), and how many have arrived since."""
        self.body_too_slow = False
        """Whether the body timer runs out for a body's rate, not for a pause."""
        self.head_bytes: int | None = 0
        """Bytes of the request head being read; ``None`` from its end to the end of its body."""
        self.body_left: int | None = None
        """Bytes still to come of a body of known length (``None``: chunked)."""
        self.head_parser: httptools.HttpRequestParser | None = None
        """The parser that read an ignored upgrade's head, set aside while ``self.parser`` reads its body."""
        self.fed_tail = b""
        """The last bytes fed to the parser, where a blank line may have begun."""
        self.refused = False
        self.due: bytes | None = None
        """A refusal to send once the requests before it are answered."""
        self.client_done = False
        """Whether the client has closed its sending side: the connection closes after the answers due."""

    def connection_made(self, transport):
        super().connection_made(transport)
        if len(self.connections) > self.max_connections:
            self._refuse(raw_answer(503, "Service Unavailable", f"more than {self.max_connections} connections "
                                    "are open (BURDEN_MAX_CONNECTIONS); retry", "too_many_connections",
                                    {"Retry-After": str(RETRY_AFTER_S)}))
            return
        self._await_head()

    def data_received(self, data: bytes):
        self.read_at = self.loop.time()
        if self.body_held and self.head_bytes is None:
            # Let go since its timer ran out: a whole timeout, and its bytes counted, from this read (its own too).
            self._count_body_afresh(self.read_at)
        while data and self._reading():
            cut = self._piece_end(data)
            piece, data = data[:cut], data[cut:]
            if self.head_bytes is not None:
                self.head_bytes += len(piece)
            else:
                self.body_received += len(piece)
                if self.body_left is not None:
                    self.body_left -= len(piece)
            self.fed_tail = (self.fed_tail + piece[-3:])[-3:]
            super().data_received(piece)
            if self.head_bytes is not None and self.head_bytes >= MAX_HEAD_BYTES:  # and the head goes on
                self._refuse(raw_answer(431, "Request Header Fields Too Large", f"the request head is longer than "
                                        f"{MAX_HEAD_BYTES} bytes", "header_too_large", {}))
        if self.head_bytes is None and self._reading():
            self._await_body(self.read_at)

    def _reading(self) -> bool:
        """Whether the connection's reads are still parsed here: not after a refusal, a close, or an
        upgrade to a WebSocket (uvicorn hands the connection over and drops the rest of the read)."""
        return not (self.refused or self.transport.is_closing()) and self.transport.get_protocol() is self

    def _piece_end(self, data: bytes) -> int:
        """Where the next piece to feed ends in ``data``: at the end of a body of known length, else after
        the next blank line, and within a head, before it passes :data:`MAX_HEAD_BYTES`."""
        if self.head_bytes is None and self.body_left is not None:
            return self.body_left
        room = len(data) if self.head_bytes is None else MAX_HEAD_BYTES - self.head_bytes
        return min(room, blank_line_end(self.fed_tail, data))

    def on_headers_complete(self):
        self._stop_waiting()
        self.head_bytes, self.body_left = None, declared_length(self.headers)
        self._count_body_afresh(self.read_at)
        upgrade_body_parser = self._upgrade_body_parser()  # before the request is run: it may refuse the framing
        super().on_headers_complete()
        if upgrade_body_parser is not None:
            self.head_parser, self.parser = self.parser, upgrade_body_parser

    def _upgrade_body_parser(self) -> httptools.HttpRequestParser | None:
        """A parser for the body of the request just read if it offers an upgrade that is ignored, and has one."""
        if not self._ignores_upgrade() or self.body_left == 0:
            return None
        framing = framing_of(self.headers)
        return body_parser(framing, self.on_body, self._upgrade_body_complete) if framing else None

    def _upgrade_body_complete(self):
        self.parser, self.head_parser = self.head_parser, None
        self.on_message_complete()

    def on_message_complete(self):
        if self.head_parser is not None:  # llhttp ends an ignored upgrade's request at its head
            return
        self._stop_waiting()
        self.head_bytes = 0
        super().on_message_complete()
        if self._answered_before_its_body_ended():
            self._await_head()

    def _answered_before_its_body_ended(self) -> bool:
        """Whether the request just read was answered before its body ended (a 404 that reads no body,
        say). A WebSocket upgrade request has no cycle of its own: ``self.cycle`` is the one before it."""
        return not self._upgrades_to_websocket() and self.cycle.response_complete

    def _upgrades_to_websocket(self) -> bool:
        """Whether the request just read hands the connection over to a WebSocket (uvicorn's test)."""
        return self.parser.should_upgrade() and self._should_upgrade()

    def _ignores_upgrade(self) -> bool:
        """Whether the request just read offers an upgrade that is ignored (any but a WebSocket's, or a
        CONNECT): llhttp ends it at its head and takes what follows for the other protocol."""
        return self.parser.should_upgrade() and not self._should_upgrade()

    def send_400_response(self, msg: str):
        """A request httptools cannot parse, in the service's error shape instead of uvicorn's plain text:
        after the answers to the requests before it when its head is what fails (a made-up method, a raw
        space or non-ASCII byte in the path, a bad header); at once when its head was read and its body's
        framing fails (``Transfer-Encoding: gzip``), the app seeing the client gone, as uvicorn does. The
        reason has what llhttp found (``Duplicate Content-Length``), which uvicorn calls this without:
        it calls this while it handles the parser's error."""
        parser_error = innermost_parser_error(sys.exception())
        found = f"{msg.removesuffix('.')}: {parser_error}." if parser_error is not None else msg
        answer = raw_answer(400, "Bad Request", f"{found} It is not HTTP/1.1 as the service reads it: check the "
                            "request line (a method such as GET or POST, the path percent-encoded, HTTP/1.1), "
                            "the headers (name: value, CRLF line ends, one Content-Length or Transfer-Encoding: "
                            "chunked) and a chunked body's chunk sizes (hexadecimal)", "bad_request", {})
        if self.head_bytes is not None:  # within a head: the cycle, if any, is a request's before it
            self._refuse(answer)
            return
        self._refuse_body(answer)

    def _unsupported_upgrade_warning(self):
        """Nothing: uvicorn warns here of each upgrade it does not make, which this protocol ignores and
        serves as HTTP/1.1."""

    def on_response_complete(self):
        next_head_complete = bool(self.pipeline)
        super().on_response_complete()
        if next_head_complete or self.transport.is_closing():
            return
        if self.due is not None:
            self._answer_and_close(self.due)
        elif self.client_done:
            self.transport.close()
        elif self.head_bytes is not None:  # else the body is still arriving: the head is awaited from its end
            self._await_head()

    def eof_received(self) -> bool | None:
        """The client has closed its sending side (``shutdown(SHUT_WR)``, ``nc -N``): what it sent whole is
        still answered, then the connection closed (asyncio would close it at once, dropping the answers,
        a dump's 201 among them), and a request it left half-sent is answered 400. Whether to keep the
        connection open meanwhile."""
        if self.refused:
            return self.due is not None and not self.cycle.response_complete
        if self.head_bytes is None and not self.cycle.response_started:
            self._refuse_body(incomplete_request("before the request body ended: it sent fewer bytes than its "
                                                 "Content-Length, or no last chunk (0 and a blank line)"))
        elif self.head_bytes:
            self._refuse(incomplete_request("within a request head (a blank line ends a head)"))
        elif self.cycle is None or (self.cycle.response_complete and not self.pipeline):
            return None
        self.client_done = True
        return True

    def connection_lost(self, exc):
        self._stop_waiting()
        super().connection_lost(exc)

    def _await_head(self):
        self._stop_waiting()
        self.timer = self.loop.call_later(self.header_timeout, self._head_timed_out)
        self.late_read_awaited = False

    def _await_body(self, since: float, held: bool = False):
        """Time the due body: a pause of a timeout from ``since`` (loop time), or its rate."""
        self._stop_waiting()
        self.body_held = held
        pause_end = since + self.header_timeout
        rate_end = self.body_since + self.header_timeout + self.body_received / MIN_BODY_BYTES_PER_S
        self.body_too_slow = rate_end < pause_end
        self.timer = self.loop.call_at(min(pause_end, rate_end), self._body_timed_out)
        self.late_read_awaited = False

    def _count_body_afresh(self, since: float):
        self.body_since, self.body_received = since, 0

    def _stop_waiting(self):
        if self.timer is not None:
            self.timer.cancel()
            self.timer = None

    def _head_timed_out(self):
        self.timer = None
        if self.transport.is_closing() or self._awaits_a_late_read(self._head_timed_out):
            return
        self._refuse(raw_answer(408, "Request Timeout", f"no whole request head within "
                                f"{self.header_timeout:g} s (BURDEN_HEADER_TIMEOUT_S)", "header_timeout", {}))

    def _awaits_a_late_read(self, timed_out) -> bool:
        """Whether the timer that just ran out is set again, :data:`LATE_READ_S` on, to call ``timed_out``
        once more: the first time it runs out with the client's bytes waiting unread."""
        if self.late_read_awaited or not self._bytes_waiting():
            return False
        self.timer, self.late_read_awaited = self.loop.call_later(LATE_READ_S, timed_out), True
        return True

    def _bytes_waiting(self) -> bool:
        """Whether bytes the client sent wait unread in the kernel (``FIONREAD`` on the connection's socket)."""
        sock = self.transport.get_extra_info("socket")
        if sock is None:
            return False
        try:
            return struct.unpack("i", fcntl.ioctl(sock.fileno(), termios.FIONREAD, bytes(4)))[0] > 0
        except (OSError, ValueError):  # closed meanwhile
            return False

    def _body_timed_out(self):
        self.timer = None
        if self.transport.is_closing() or self._awaits_a_late_read(self._body_timed_out):
            return
        held = self._body_held_back()
        if held or self.body_held:  # or let go since the timer last ran out, just now maybe: a whole timeout more
            now = self.loop.time()
            self._count_body_afresh(now)
            self._await_body(now, held)
            return
        answer = b"" if self.cycle.response_started else raw_answer(
            408, "Request Timeout", self._body_timeout_reason(), "body_timeout", {})
        self._end_cycle()
        self._answer_and_close(answer)

    def _body_timeout_reason(self) -> str:
        if self.body_too_slow:
            return (f"the request body arrives too slowly: {self.body_received:,} bytes in "
                    f"{self.loop.time() - self.body_since:.1f} s, where a body may take {self.header_timeout:g} s "
                    f"(BURDEN_HEADER_TIMEOUT_S) and 1 s more for each {MIN_BODY_BYTES_PER_S} bytes")
        return (f"the request body stopped arriving: no byte of it for {self.header_timeout:g} s "
                "(BURDEN_HEADER_TIMEOUT_S)")

    def _refuse_body(self, answer: bytes):
        """End the request whose body is being read with ``answer``: at once, its app seeing the client
        gone, or, where it waits for the answers before it (pipelined), after them, its app never run."""
        waiting = next((entry for entry in self.pipeline if entry[0] is self.cycle), None)
        if waiting is None:
            self._end_cycle()
            self._answer_and_close(answer)
            return
        self.pipeline.remove(waiting)
        self._refuse(answer)

    def _end_cycle(self):
        """Read no more, and end the request being read as uvicorn's ``connection_lost`` would: its app
        reads a disconnect, and its answer is dropped."""
        self._stop_waiting()
        self.refused = True
        if self.cycle is not None:
            self.cycle.disconnected = True
            self.cycle.message_event.set()

    def _body_held_back(self) -> bool:
        """Whether the due body is held back by the service rather than by the client: a pipelined request
        waiting for the answers before it, reading paused until the app takes what uvicorn has read, or a
        client waiting for its ``100 Continue``."""
        return bool(self.pipeline) or self.flow.read_paused or self.cycle.waiting_for_100_continue

    def _refuse(self, answer: bytes):
        """Read no more requests, and send ``answer`` once the requests read are answered (a head
        too long may follow pipelined requests)."""
        self._stop_waiting()
        self.refused = True
        if self.cycle is not None and not self.cycle.response_complete:
            self.due = answer
        else:
            self._answer_and_close(answer)

    def _answer_and_close(self, answer: bytes):
        """Send ``answer`` and close lingering (see the module's docstring)."""
        self.transport.write(answer)
        self.transport.write_eof()
        self.loop.call_later(LINGER_S, self.transport.close)


def guarded_protocol(header_timeout: float, max_connections: int):
    """The protocol factory for ``uvicorn.run(http=...)``."""
    return functools.partial(GuardedProtocol, header_timeout=header_timeout, max_connections=max_connections)

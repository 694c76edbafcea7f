"""More edges of HTTP against a real ``burden serve``: a query parameter given twice, a body not in UTF-8
or compressed;
the uvicorn protocol that the service's own overrides, checked against the uvicorn installed; and the
body timer's choices, on that protocol fed by hand under a clock that the test moves: between a pause
and a rate, and what a body let go after the timer found it held back is given."""

from __future__ import annotations

import ast
import asyncio
import codecs
import gzip
import inspect
import json
import re
import textwrap
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest
import uvicorn
from uvicorn.config import Config
from uvicorn.protocols.http.flow_control import FlowControl
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol, RequestResponseCycle
from uvicorn.server import ServerState

from burden.service.bench.server import running_server
from burden.service.connections import GuardedProtocol
from burden.service.routes import ROUTERS
from burden.service.routes.deps import query_names
from tests.service.api_bodies import TRAJECTORY


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("edges2")) as s:
        yield s


@pytest.fixture
def http(server):
    with httpx.Client(base_url=server.url, timeout=30.0) as c:
        yield c


def query_parameters() -> list[tuple[str, str, str]]:
    """The method, path (any path parameter ``x``) and name of each query parameter of each route."""
    return [(sorted(route.methods)[0], re.sub(r"\{[^}]+\}", "x", route.path), name)
            for router in ROUTERS for route in router.routes for name in query_names(route.dependant)]


def test_every_query_parameter_given_twice_is_a_422_naming_it(http):
    declared = query_parameters()
    assert ("GET", "/v1/dumps", "limit") in declared and ("GET", "/v1/dumps", "before") in declared
    for method, path, name in declared:
        answer = http.request(method, f"{path}?{name}=5&{name}=7")
        [item] = answer.json()["detail"]
        assert answer.status_code == 422, (path, name, answer.text)
        assert (item["field"], item["type"], item["loc"]) == (name, "repeated_parameter", ["query", name])
        assert "given 2 times" in item["reason"] and "give it once" in item["reason"]


def test_a_query_parameter_given_once_is_read_and_one_given_twice_anywhere_is_refused(http):
    assert http.get("/v1/dumps?limit=5&before=7").status_code == 200
    answer = http.get("/v1/dumps?before=9&limit=5&before=7")
    assert answer.status_code == 422 and answer.json()["detail"][0]["field"] == "before"
    assert http.head("/v1/dumps?limit=5&limit=7").status_code == 422


UTF_16_AND_32 = ["utf-16", "utf-16-le", "utf-16-be", "utf-32", "utf-32-le", "utf-32-be"]
"""Python's names: ``utf-16`` and ``utf-32`` write a byte order mark, the others none."""


def post_json(http, content: bytes, content_type: str = "application/json") -> httpx.Response:
    return http.post("/v1/trajectories", content=content, headers={"content-type": content_type})


@pytest.mark.parametrize("encoding", UTF_16_AND_32)
def test_a_body_in_utf16_or_utf32_is_refused_naming_its_encoding_and_the_fix(http, encoding):
    answer = post_json(http, json.dumps(TRAJECTORY).encode(encoding))
    [item] = answer.json()["detail"]
    assert answer.status_code == 422 and (item["field"], item["type"]) == ("body", "json_invalid")
    assert f"its first bytes are those of {encoding.upper()}, not UTF-8" in item["reason"]
    assert item["reason"].endswith("send the body as UTF-8")


def test_a_body_in_utf16_is_refused_whatever_charset_its_content_type_names(http):
    answer = post_json(http, json.dumps(TRAJECTORY).encode("utf-16"), "application/json; charset=utf-16")
    reason = answer.json()["detail"][0]["reason"]
    assert answer.status_code == 422 and "UTF-16, not UTF-8" in reason and "charset=utf-16, which is not read" in reason


def test_a_utf8_byte_order_mark_is_ignored(http):
    plain = post_json(http, json.dumps(TRAJECTORY).encode())
    marked = post_json(http, codecs.BOM_UTF8 + json.dumps(TRAJECTORY).encode())
    assert plain.status_code == marked.status_code == 200
    assert marked.json()["results"] == plain.json()["results"]


def test_an_encoded_surrogate_half_is_not_utf8(http):
    answer = post_json(http, json.dumps({**TRAJECTORY, "material": "@"}).encode().replace(b"@", b"\xed\xa0\x80"))
    [item] = answer.json()["detail"]
    assert answer.status_code == 422 and item["type"] == "json_invalid"
    assert "byte 0xed at position" in item["reason"] and "send the body as UTF-8" in item["reason"]


UVICORN_HOOKS = {"connection_made", "data_received", "eof_received", "connection_lost", "on_headers_complete",
                 "on_message_complete", "on_response_complete", "send_400_response", "_unsupported_upgrade_warning"}
"""The methods of uvicorn's httptools protocol that :class:`GuardedProtocol` overrides: asyncio's, the
parser's callbacks, and uvicorn's own, private ones among them."""
UVICORN_CALLED = {"_should_upgrade", "on_body"}
"""The methods of uvicorn's protocol that :class:`GuardedProtocol` calls without overriding them."""
UVICORN_STATE = {"connections", "cycle", "flow", "headers", "loop", "parser", "pipeline", "transport"}
"""What of uvicorn's protocol's state :class:`GuardedProtocol` reads."""


def attributes_set_in_init(cls) -> set[str]:
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls.__init__)))
    return {node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
            and isinstance(node.value, ast.Name) and node.value.id == "self"}


def test_the_uvicorn_methods_the_protocol_overrides_are_uvicorns_and_none_other():
    """A uvicorn that renames or drops one of them (the private ones most likely) would leave an override
    that nothing calls; one that adds a method of the name of one of the protocol's own, an override
    that nothing meant. Either fails here, naming the method: check the protocol against that uvicorn
    before widening pyproject.toml's bound on it (docs/service.md, "Why each dependency")."""
    methods = {name for name, value in vars(GuardedProtocol).items() if callable(value) and not name.startswith("__")}
    assert UVICORN_HOOKS <= methods  # this list is of overrides
    uvicorns = set(dir(HttpToolsProtocol))
    assert not UVICORN_HOOKS - uvicorns, f"uvicorn {uvicorn.__version__} has none of {UVICORN_HOOKS - uvicorns}"
    assert not UVICORN_CALLED - uvicorns, f"uvicorn {uvicorn.__version__} has none of {UVICORN_CALLED - uvicorns}"
    clashing = methods & uvicorns - UVICORN_HOOKS
    assert not clashing, f"uvicorn {uvicorn.__version__} has methods named as the protocol's own: {clashing}"


async def no_app(scope, receive, send):
    """An ASGI app for a protocol that serves nothing."""


def test_the_uvicorn_state_the_protocol_reads_is_uvicorns_and_its_own_is_not():
    plain = HttpToolsProtocol(Config(no_app), ServerState(), {}, _loop=asyncio.new_event_loop())
    plain.loop.close()
    assert UVICORN_STATE <= set(vars(plain))
    own = attributes_set_in_init(GuardedProtocol)
    assert own and not own & (set(vars(plain)) | set(dir(HttpToolsProtocol)))
    cycle_state = attributes_set_in_init(RequestResponseCycle)
    assert {"waiting_for_100_continue", "response_started", "response_complete", "disconnected",
            "message_event"} <= cycle_state
    assert "read_paused" in attributes_set_in_init(FlowControl)


@pytest.mark.parametrize("coding", ["gzip", "br", "deflate, gzip"])
def test_a_body_with_a_content_encoding_is_a_415_saying_to_send_it_uncompressed(http, coding):
    content = gzip.compress(json.dumps(TRAJECTORY).encode()) if coding == "gzip" else json.dumps(TRAJECTORY).encode()
    answer = http.post("/v1/trajectories", content=content,
                       headers={"content-type": "application/json", "content-encoding": coding})
    [item] = answer.json()["detail"]
    assert answer.status_code == 415 and (item["field"], item["type"]) == ("Content-Encoding", "content_encoding")
    assert f"send it without Content-Encoding (got {coding})" in item["reason"]


def test_a_body_with_the_identity_coding_is_read(http):
    headers = {"content-type": "application/json", "content-encoding": "identity"}
    answer = http.post("/v1/trajectories", content=json.dumps(TRAJECTORY).encode(), headers=headers)
    assert answer.status_code == 200 and len(answer.json()["results"]) == len(TRAJECTORY["angles_deg"])


class CrawlingClock(asyncio.SelectorEventLoop):
    """An event loop whose clock moves on 10 ms each time it is read: a server too busy to parse a
    request in less time than its body's few bytes may take at the slowest rate."""

    def __init__(self):
        super().__init__()
        self.now = 0.0

    def time(self) -> float:
        self.now += 0.01
        return self.now


class UnhurriedTransport(asyncio.Transport):
    """A transport that keeps what is written, with no socket to read or close: the protocol's timers are
    all that moves."""

    def __init__(self):
        super().__init__()
        self.protocol, self.written = None, []

    def is_closing(self) -> bool:
        return False

    def get_protocol(self):
        return self.protocol

    def write(self, data: bytes):
        self.written.append(data)

    def pause_reading(self):
        """Nothing is read here but what the test hands the protocol."""

    def resume_reading(self):
        """As :meth:`pause_reading`."""

    def close(self):
        """No socket to close."""


@contextmanager
def fed_by_hand(loop: asyncio.AbstractEventLoop) -> Iterator[tuple[GuardedProtocol, UnhurriedTransport]]:
    """A :class:`GuardedProtocol` with a 2 s timeout on ``loop``, which is never run, connected to an
    :class:`UnhurriedTransport`: the test feeds it and runs its timers. The apps' tasks it starts are
    cancelled after the block, and the loop closed."""
    transport = UnhurriedTransport()
    protocol = GuardedProtocol(Config(no_app), ServerState(), {}, _loop=loop, header_timeout=2.0, max_connections=1)
    transport.protocol = protocol
    try:
        protocol.connection_made(transport)
        yield protocol, transport
        protocol.connection_lost(None)
        tasks = asyncio.all_tasks(loop)
        for task in tasks:
            task.cancel()
        loop.run_until_complete(asyncio.gather(*tasks, return_exceptions=True))
    finally:
        loop.close()


def test_a_body_that_shares_its_heads_read_is_timed_for_a_pause_however_slow_the_parse():
    """Its rate is counted from its first byte, read with its head: it may take a timeout and more
    from that read, so a body that stops arriving there is always 'stopped arriving', never 'too slow'
    (its rate was counted from the head's parse, which a slow server may end after 1 ms: CI saw it)."""
    with fed_by_hand(CrawlingClock()) as (protocol, transport):
        protocol.data_received(b"POST /v1/corrections HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n" + b'{"a"')
        assert (protocol.body_received, protocol.body_too_slow) == (4, False)
        assert protocol.timer.when() == protocol.body_since + 2.0
    assert transport.written == []


class HandClock(asyncio.SelectorEventLoop):
    """An event loop whose clock stands still until the test moves it."""

    def __init__(self):
        super().__init__()
        self.now = 0.0

    def time(self) -> float:
        return self.now


def timer_runs_out(protocol: GuardedProtocol):
    """Move the protocol's :class:`HandClock` on to when its body timer is due, and run the timer there,
    as the loop would."""
    timer, protocol.loop.now = protocol.timer, protocol.timer.when()
    timer.cancel()
    protocol._body_timed_out()


PIPELINED = (b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"
             b"POST /v1/corrections HTTP/1.1\r\nHost: x\r\nContent-Length: 300\r\n\r\n")
"""A request, and one pipelined after it whose body is held back until the first one's answer ends
(which :meth:`GuardedProtocol.on_response_complete`, uvicorn's callback for it, says here)."""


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
    a second apart: it may take a timeout, and a little more for its bytes, from the first of them,
    which the second keeps within (its rate was counted from the run-out: cut just after 4 s)."""
    with fed_by_hand(HandClock()) as (protocol, transport):
        protocol.data_received(PIPELINED)
        timer_runs_out(protocol)
        protocol.loop.now = 3.9
        protocol.on_response_complete()
        protocol.data_received(b"x" * 100)
        protocol.loop.now = 4.9
        protocol.data_received(b"x" * 100)
        assert protocol.body_too_slow and protocol.timer.when() == pytest.approx(3.9 + 2.0, abs=0.05)
    assert transport.written == []


def test_the_read_that_finds_a_body_let_go_counts_toward_its_rate():
    """Its bytes were counted, then the count begun afresh from that read: a read after a pause in the
    flow (up to uvicorn's 256 KiB high-water mark) earned the body no time."""
    with fed_by_hand(HandClock()) as (protocol, transport):
        protocol.data_received(PIPELINED)
        timer_runs_out(protocol)
        protocol.loop.now = 3.0
        protocol.on_response_complete()
        protocol.data_received(b"x" * 100)
        assert (protocol.body_since, protocol.body_received, protocol.body_held) == (3.0, 100, False)
    assert transport.written == []


def test_a_body_held_when_its_request_ended_leaves_the_next_bodys_count_alone():
    """A body held back at its timer's run-out and then read whole in one read with the next request's head
    left ``body_held`` set: the next body was taken for one let go, its rate counted from its head's read,
    not from its first byte."""
    with fed_by_hand(HandClock()) as (protocol, transport):
        protocol.data_received(PIPELINED)
        timer_runs_out(protocol)
        protocol.loop.now = 3.0
        protocol.on_response_complete()
        protocol.data_received(b"x" * 300 + b"POST /v1/corrections HTTP/1.1\r\nHost: x\r\nContent-Length: 300\r\n\r\n")
        protocol.loop.now = 3.5
        protocol.data_received(b"x" * 100)
        assert (protocol.body_since, protocol.body_received) == (3.5, 100)
    assert transport.written == []

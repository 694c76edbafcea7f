"""More edges of HTTP against a real ``burden serve``: a query parameter given twice, a body not in UTF-8
or compressed; and the uvicorn protocol that the service's own overrides, checked against the uvicorn
installed."""

from __future__ import annotations

import ast
import asyncio
import codecs
import gzip
import inspect
import json
import re
import textwrap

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
from tests.service.api_bodies import TRAJECTORY, dump_body
from tests.service.raw_http import no_app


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


def test_a_query_parameter_a_v1_route_does_not_declare_is_a_422_naming_it(http):
    for path, valid in (("/v1/dumps?limt=5", ["before", "limit"]), ("/v1/dumps/x?verbose=1", [])):
        answer = http.get(path)
        [item] = answer.json()["detail"]
        assert answer.status_code == 422, answer.text
        assert (item["type"], item["loc"], item["valid"]) == ("extra_forbidden", ["query", item["field"]], valid)
    answer = http.post("/v1/dumps?dry_run=1", json=dump_body("not-a-dry-run"))  # not logged as a real dump
    assert answer.status_code == 422 and answer.json()["detail"][0]["field"] == "dry_run"
    assert http.get("/v1/dumps/not-a-dry-run").status_code == 404
    assert http.post("/v1/trajectories?points=1", json=TRAJECTORY).json()["detail"][0]["field"] == "points"
    assert http.get("/v1/state?x=1").status_code == http.get("/v1/furnace?x=1").status_code == 422


def test_probes_and_pages_take_parameters_of_their_own(http):
    assert {http.get(f"{path}?cache_bust=1").status_code for path in ("/healthz", "/readyz", "/metrics", "/ui")} == {
        200}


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


@pytest.mark.parametrize("coding", ["identity", "", "IDENTITY"])
def test_a_body_with_the_identity_coding_or_none_listed_is_read(http, coding):
    headers = {"content-type": "application/json", "content-encoding": coding}
    answer = http.post("/v1/trajectories", content=json.dumps(TRAJECTORY).encode(), headers=headers)
    assert answer.status_code == 200 and len(answer.json()["results"]) == len(TRAJECTORY["angles_deg"])


def test_a_coding_in_a_second_content_encoding_header_is_a_415(http):
    headers = [("content-type", "application/json"), ("content-encoding", "identity"), ("content-encoding", "gzip")]
    answer = http.post("/v1/trajectories", content=gzip.compress(json.dumps(TRAJECTORY).encode()), headers=headers)
    assert answer.status_code == 415 and "(got identity, gzip)" in answer.json()["detail"][0]["reason"]


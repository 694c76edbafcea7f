"""Edges of HTTP that gave 500s or worse: huge query numbers, an unexpected exception, HEAD, the
methods a 405 names, a trailing slash, bodies over the limit, bodies with every field unknown,
writes without the key, and made-up methods in the metrics."""

from __future__ import annotations

import json
import socket

import pytest

from burden.service.app import create_app
from burden.service.bench.server import running_server
from burden.service.config import Settings
from tests.service.api_bodies import dump_body
from tests.service.conftest import make_client
from tests.service.raw_http import read_answer, read_head, uvicorn_in_a_thread

OVER_ANY_SOCKET_BUFFER = 32 * 1024 * 1024
"""A body larger than the kernel's socket buffers on both ends: a server that stops reading
before the end makes the client's send fail."""
SOCKET_TIMEOUT_S = 30


def series(client) -> set[str]:
    """The metrics' series, without their values."""
    return {line.rsplit(" ", 1)[0] for line in client.get("/metrics").text.splitlines() if not line.startswith("#")}


def test_made_up_methods_add_almost_nothing_to_the_metrics(shared_client):
    for path in ("/healthz", "/nowhere/0", "/metrics"):
        shared_client.request("BREW0", path)
        shared_client.get(path)
    before = series(shared_client), len(shared_client.get("/metrics").content)
    for n in range(1, 1500):
        shared_client.request(f"BREW{n}", "/healthz" if n % 2 else f"/nowhere/{n}")
    for n in range(1, 100):
        shared_client.get(f"/nowhere/{n}")
    text = shared_client.get("/metrics").text
    assert series(shared_client) == before[0]
    assert len(text) - before[1] < 500
    assert 'method="OTHER",route="/healthz",status="405"} 751.0' in text
    assert 'method="OTHER",route="unmatched",status="404"} 750.0' in text
    assert 'method="GET",route="unmatched",status="404"} 100.0' in text


@pytest.mark.parametrize("before", [2**63, 10**30])
def test_a_before_past_any_seq_is_a_422_naming_it(shared_client, before):
    answer = shared_client.get("/v1/dumps", params={"before": before})
    assert answer.status_code == 422 and answer.json()["detail"][0]["field"] == "before"
    assert shared_client.get("/v1/dumps", params={"before": 2**63 - 1}).status_code == 200


def test_head_is_answered_as_get_without_a_body(shared_client):
    for path in ("/healthz", "/readyz", "/v1/state", "/v1/furnace", "/v1/dumps"):
        get, head = shared_client.get(path), shared_client.head(path)
        assert head.status_code == 200 and head.content == b"", path
        assert head.headers["content-length"] == get.headers["content-length"], path
    assert shared_client.head("/metrics").status_code == 200
    assert shared_client.head("/v1/dumps/none-such").status_code == 404


@pytest.mark.parametrize("method, path, allowed", [
    ("PUT", "/v1/dumps", "GET, HEAD, POST"), ("DELETE", "/v1/dumps/d-1", "GET, HEAD"),
    ("GET", "/v1/dumps/d-1/void", "POST"), ("POST", "/v1/state", "GET, HEAD"), ("POST", "/openapi.json", "GET, HEAD"),
])
def test_a_405_names_every_method_its_path_answers(shared_client, method, path, allowed):
    """The router named the first route's methods only: PUT /v1/dumps was told Allow: POST."""
    answer = shared_client.request(method, path)
    assert answer.status_code == 405 and answer.headers["allow"] == allowed
    assert answer.json()["detail"][0]["reason"] == f"{method} is not served here: this path answers {allowed}"


def test_a_trailing_slash_is_not_redirected(tmp_path):
    """A redirect would be built from the Host header, which a service on every interface does not check."""
    with make_client(Settings(db=str(tmp_path / "b.db"), host="0.0.0.0")) as client:
        answer = client.post("/v1/dumps/", json=dump_body("slash", "coke"), headers={"Host": "evil.example"},
                             follow_redirects=False)
    assert answer.status_code == 404 and "location" not in answer.headers


def test_sixty_thousand_unknown_fields_get_a_short_answer(shared_client):
    body = {**dump_body("many", "coke"), **{f"u{n}": 0 for n in range(60_000)}}  # 0.7 MB, under the limit
    answer = shared_client.post("/v1/dumps", json=body)
    assert answer.status_code == 422 and len(answer.content) < 50_000
    items = answer.json()["detail"]
    assert len(items) == 21 and items[-1]["type"] == "more_errors" and "59,980 more" in items[-1]["reason"]


def test_a_field_name_as_long_as_the_body_is_cut(shared_client):
    answer = shared_client.post("/v1/dumps", json={**dump_body("long", "coke"), "x" * 500_000: 1})
    assert answer.status_code == 422 and len(answer.content) < 10_000


def test_a_write_without_the_key_is_refused_before_its_body_is_read(tmp_path):
    with make_client(Settings(db=str(tmp_path / "k.db"), api_key="plant-key")) as client:
        for content in (b"{not json", json.dumps({f"f{n}": n for n in range(10_000)}).encode()):
            answer = client.post("/v1/dumps", content=content, headers={"content-type": "application/json"})
            assert answer.status_code == 401 and answer.json()["detail"][0]["field"] == "X-API-Key"
        keyed = client.post("/v1/dumps", content=b"{not json",
                            headers={"content-type": "application/json", "X-API-Key": "plant-key"})
        assert keyed.status_code == 422


def test_a_500_carries_the_request_id_and_keeps_the_connection(tmp_path):
    app = create_app(Settings(db=str(tmp_path / "boom.db")))
    with uvicorn_in_a_thread(app) as port, socket.create_connection(("127.0.0.1", port), SOCKET_TIMEOUT_S) as sock:
        app.state.furnace_state.describe = lambda: 1 / 0  # an error of the code, in a real route
        sock.sendall(b"GET /v1/state HTTP/1.1\r\nHost: localhost\r\nX-Request-ID: boom-1\r\n\r\n")
        status, headers, body = read_answer(sock)
        assert status.startswith("HTTP/1.1 500") and headers["x-request-id"] == "boom-1"
        assert json.loads(body)["detail"][0]["type"] == "internal_error" and "connection" not in headers
        sock.sendall(b"HEAD /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n")  # the same connection is still served
        status, headers, rest = read_head(sock)
        assert status.startswith("HTTP/1.1 200") and int(headers["content-length"]) > 0 and rest == b""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("edges")) as s:
        yield s


@pytest.mark.parametrize("chunked", [False, True])
def test_a_body_over_the_limit_is_read_to_its_end_so_the_client_always_reads_the_413(server, chunked):
    with socket.create_connection(("127.0.0.1", server.port), SOCKET_TIMEOUT_S) as sock:
        if chunked:
            chunk = b" " * (1024 * 1024)
            frame = f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n"
            sock.sendall(b"POST /v1/dumps HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
                         b"Transfer-Encoding: chunked\r\n\r\n" + frame * (OVER_ANY_SOCKET_BUFFER // len(chunk))
                         + b"0\r\n\r\n")
        else:
            sock.sendall(b"POST /v1/dumps HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
                         + f"Content-Length: {OVER_ANY_SOCKET_BUFFER}\r\n\r\n".encode() + b" " * OVER_ANY_SOCKET_BUFFER)
        status, headers, body = read_answer(sock)
        assert status.startswith("HTTP/1.1 413") and json.loads(body)["detail"][0]["type"] == "body_too_large"
        assert headers["x-request-id"]

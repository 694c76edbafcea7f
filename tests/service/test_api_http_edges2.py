"""More edges of HTTP against a real ``burden serve``: a query parameter given twice, a body not in UTF-8."""

from __future__ import annotations

import codecs
import json
import re

import httpx
import pytest

from burden.service.bench.server import running_server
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

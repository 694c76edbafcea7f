"""More edges of HTTP against a real ``burden serve``: a query parameter given twice."""

from __future__ import annotations

import re

import httpx
import pytest

from burden.service.bench.server import running_server
from burden.service.routes import ROUTERS
from burden.service.routes.deps import query_names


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

"""The Host header against the names the service answers to (docs/service.md, "Security and logs").

A service on a loopback address answers only to its loopback names by default, so that a page of
another site whose name was made to resolve to 127.0.0.1 (DNS rebinding) is refused; one that
listens on every interface answers to any name unless ``BURDEN_ALLOWED_HOSTS`` says otherwise.
"""

from __future__ import annotations

import json
import socket

import httpx
import pytest
from pydantic import ValidationError

from burden.service.bench.server import running_server
from burden.service.config import Settings
from burden.service.hosts import host_name
from tests.service.conftest import make_client
from tests.service.raw_http import read_answer


@pytest.mark.parametrize("value, name", [("localhost", "localhost"), ("LocalHost:8000", "localhost"),
                                         ("127.0.0.1:80", "127.0.0.1"), ("[::1]:8000", "::1"), ("[::1]", "::1"),
                                         ("burden-l2.plant.", "burden-l2.plant"), ("::1", "::1"), ("", "")])
def test_the_name_in_a_host_header(value, name):
    assert host_name(value) == name


def refused_item(answer: httpx.Response) -> dict:
    assert answer.status_code == 400, answer.text
    (item,) = answer.json()["detail"]
    assert item["field"] == "Host" and item["loc"] == ["header", "host"]
    return item


def test_a_loopback_service_refuses_another_sites_name_and_says_how_to_allow_one(tmp_path):
    with make_client(Settings(db=str(tmp_path / "b.db"))) as client:
        for host in ("localhost", "localhost:8000", "127.0.0.1:8000", "[::1]:8000"):
            assert client.get("/healthz", headers={"Host": host}).status_code == 200, host
        item = refused_item(client.get("/v1/dumps", headers={"Host": "rebound.example:8000"}))
    assert item["type"] == "host_not_allowed"
    assert item["reason"].startswith("names 'rebound.example', which this service does not answer to (it answers "
                                     "to 127.0.0.1, ::1, localhost)")
    assert "BURDEN_ALLOWED_HOSTS" in item["reason"]


def test_a_host_given_twice_is_refused(tmp_path):
    with make_client(Settings(db=str(tmp_path / "b.db"))) as client:
        item = refused_item(client.get("/healthz", headers=[("Host", "localhost"), ("Host", "localhost")]))
    assert item["type"] == "host_repeated" and item["reason"] == "is given 2 times: give it once"


@pytest.mark.parametrize("settings, answered, refused", [
    ({"host": "0.0.0.0"}, ["rebound.example", "burden-l2"], []),
    ({"allowed_hosts": ["Burden-L2", "10.1.2.3"]}, ["burden-l2:8000", "10.1.2.3", "localhost"], ["rebound.example"]),
    # the container's health check asks 127.0.0.1 whatever names the plant lists
    ({"host": "0.0.0.0", "allowed_hosts": ["burden-l2"]}, ["burden-l2", "127.0.0.1:8000"], ["10.1.2.3"]),
    ({"allowed_hosts": ["*"]}, ["rebound.example", "localhost"], []),
    ({"host": "127.0.0.5"}, ["127.0.0.5", "localhost"], ["rebound.example"]),
])
def test_the_names_answered_follow_the_settings(tmp_path, settings, answered, refused):
    with make_client(Settings(db=str(tmp_path / "b.db"), **settings)) as client:
        for host in answered:
            assert client.get("/healthz", headers={"Host": host}).status_code == 200, host
        for host in refused:
            assert refused_item(client.get("/healthz", headers={"Host": host}))["type"] == "host_not_allowed"


@pytest.mark.parametrize("names, reason", [
    ([], "is empty, which would refuse every request"),
    (["burden-l2:8000"], "give the name without the port (burden-l2)"),
    (["plant server"], "is not a host name or an address"),
    (["http://burden-l2"], "is not a host name or an address"),
    (["1::x::2"], "is neither a host name nor an IPv6 address"),
])
def test_a_bad_allowed_hosts_setting_says_what_is_wrong(names, reason):
    with pytest.raises(ValidationError, match="allowed_hosts") as raised:
        Settings(allowed_hosts=names)
    assert reason in str(raised.value)


@pytest.mark.parametrize("variable, names", [('["burden-l2", "10.1.2.3"]', ["burden-l2", "10.1.2.3"]),
                                             ("burden-l2, 10.1.2.3", ["burden-l2", "10.1.2.3"]), ("*", ["*"]),
                                             ("burden-l2, *", ["burden-l2", "*"])])
def test_the_variable_takes_a_json_list_or_names_between_commas(monkeypatch, variable, names):
    monkeypatch.setenv("BURDEN_ALLOWED_HOSTS", variable)
    assert Settings().allowed_hosts == names


def raw_get(port: int, head: bytes) -> tuple[str, bytes]:
    with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
        sock.sendall(head)
        status, _, body = read_answer(sock)
    return status, body


def test_burden_serve_refuses_a_rebound_name_and_logs_why(tmp_path):
    """A real ``burden serve`` on 127.0.0.1: a request naming another site is refused, one without a
    Host header (HTTP/1.0, no browser's) is answered, and the log line says why the first was refused."""
    with running_server(tmp_path) as server:
        status, body = raw_get(server.port, b"GET /v1/dumps HTTP/1.1\r\nHost: rebound.example\r\nConnection: close"
                                            b"\r\n\r\n")
        assert status.startswith("HTTP/1.1 400") and json.loads(body)["detail"][0]["type"] == "host_not_allowed"
        status, body = raw_get(server.port, b"GET /healthz HTTP/1.0\r\n\r\n")
        assert status.startswith("HTTP/1.1 200") and json.loads(body) == {"status": "ok"}
        assert httpx.get(f"{server.url}/healthz").status_code == 200
    refused = [line for line in server.log_lines() if line.get("status") == 400]
    assert [line["refused"] for line in refused] == [{"reason": "host_not_allowed", "fields": ["Host"]}]


def test_a_cross_site_preflight_is_not_granted(shared_client):
    """A page of another site may post JSON to the service's loopback name only after a CORS preflight,
    and the service grants none: no Access-Control-Allow-Origin."""
    answer = shared_client.options("/v1/dumps", headers={"Origin": "http://rebound.example",
                                                         "Access-Control-Request-Method": "POST",
                                                         "Access-Control-Request-Headers": "content-type"})
    assert answer.status_code == 405
    assert not any(name.lower().startswith("access-control-") for name in answer.headers)

"""Every endpoint over real HTTP against a ``burden serve`` subprocess (service/bench/server.py)."""

from __future__ import annotations

import json

import httpx
import pytest

from burden.service.bench.server import running_server
from tests.service.api_bodies import CORRECTION, TRAJECTORY, charge_bodies, dump_body

API_KEY = "k3y-for-the-test-0123456789"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("http"), api_key=API_KEY, snapshot_every=3) as s:
        yield s


@pytest.fixture
def http(server):
    with httpx.Client(base_url=server.url, headers={"X-API-Key": API_KEY}, timeout=30.0) as c:
        yield c


def test_liveness_readiness_and_metrics(http):
    assert http.get("/healthz").json() == {"status": "ok"}
    assert http.get("/readyz").json()["status"] == "ready"
    metrics = http.get("/metrics")
    assert metrics.headers["content-type"].startswith("text/plain") and "burden_http_requests_total" in metrics.text


def test_furnace_and_state(http):
    assert http.get("/v1/furnace").json()["geometry"]["throat_diameter_m"] == 6.0
    assert set(http.get("/v1/state").json()) >= {"surface", "layers", "dumps_logged", "last_seq"}


def test_trajectories_and_corrections(http):
    rows = http.post("/v1/trajectories", json=TRAJECTORY).json()["results"]
    assert [r["falling_point_m"] for r in rows] == pytest.approx([0.82, 1.22, 1.62, 2.02, 2.39, 2.75], abs=0.03)
    body = {**CORRECTION, "scene": {"outputs": ["angles", "layers"]}}
    answer = http.post("/v1/corrections", json=body).json()
    assert len(answer["gears"]) == 11 and "layers" in answer


def test_dumps_are_logged_listed_shown_and_drawn(http):
    for body in charge_bodies("h", 2):
        answer = http.post("/v1/dumps", json=body)
        assert answer.status_code == 201, answer.text
    listed = http.get("/v1/dumps", params={"limit": 2}).json()
    assert [d["dump_id"] for d in listed["dumps"]] == ["h-1-ore", "h-1-coke"]
    assert http.get("/v1/dumps/h-0-ore").json()["answer"]["ratio_profile"] is not None
    plot = http.get("/v1/dumps/h-1-ore/plot.png")
    assert plot.status_code == 200 and plot.content.startswith(b"\x89PNG")


def test_retry_and_conflict(http):
    body = dump_body("h-retry", "coke", 2.0)
    first, again = http.post("/v1/dumps", json=body), http.post("/v1/dumps", json=body)
    assert (first.status_code, again.status_code) == (201, 201)
    assert again.headers["X-Idempotent-Replay"] == "true" and again.content == first.content
    assert http.post("/v1/dumps", json={**body, "stock_line_m": 2.2}).status_code == 409


def test_non_finite_json_is_a_422_not_a_500(http):
    for token in ("NaN", "Infinity", "-Infinity", "1e999"):
        content = json.dumps(dump_body("h-nan", "ore")).replace('"stock_line_m": 1.6', f'"stock_line_m": {token}')
        answer = http.post("/v1/dumps", content=content, headers={"content-type": "application/json"})
        assert answer.status_code == 422 and answer.json()["detail"][0]["field"] == "stock_line_m"
    assert http.get("/v1/dumps/h-nan").status_code == 404


def test_bodies_over_the_limit_get_413_with_or_without_a_length(http):
    big = b" " * (1_048_576 + 1)
    declared = http.post("/v1/corrections", content=big, headers={"content-type": "application/json"})
    chunked = http.post("/v1/corrections", content=iter([big[:600_000], big[600_000:]]),
                        headers={"content-type": "application/json"})
    assert chunked.request.headers.get("transfer-encoding") == "chunked"
    for answer in (declared, chunked):
        assert answer.status_code == 413 and answer.json()["detail"][0]["type"] == "body_too_large"


def test_a_body_over_its_declared_limit_is_counted_under_the_route_it_was_sent_to(http):
    big = b" " * (1_048_576 + 1)
    for path in ("/v1/trajectories", "/v1/dumps/h-big/void", "/v1/nowhere"):
        assert http.post(path, content=big, headers={"content-type": "application/json"}).status_code == 413
    metrics = http.get("/metrics").text
    for route in ("/v1/trajectories", "/v1/dumps/{dump_id}/void", "unmatched"):
        assert f'burden_inputs_rejected_total{{reason="body_too_large",route="{route}"}} 1.0' in metrics, route
        assert f'burden_http_requests_total{{method="POST",route="{route}",status="413"}} 1.0' in metrics, route


def test_dumps_need_the_api_key(server):
    body = dump_body("h-key", "coke")
    assert httpx.post(f"{server.url}/v1/dumps", json=body).status_code == 401
    assert httpx.post(f"{server.url}/v1/dumps", json=body, headers={"X-API-Key": "nope"}).status_code == 401


def test_logs_are_json_lines_with_request_ids_and_never_the_key(http, server):
    http.get("/healthz", headers={"X-Request-ID": "trace-me-7"})
    http.post("/v1/dumps", json=dump_body("h-log", "coke"), headers={"X-API-Key": API_KEY + "x"})
    requests = [line for line in server.log_lines() if line.get("event") == "request"]
    assert any(line["request_id"] == "trace-me-7" and line["status"] == 200 for line in requests)
    assert all(line["request_id"] and "duration_ms" in line for line in requests)
    assert API_KEY not in server.log_path.read_text()

"""Operations in-process: liveness, readiness, metrics, request ids, OpenAPI docs, the furnace in use."""

from __future__ import annotations

import tomllib
from importlib import resources

import pytest
from alembic import command

from burden.service.db import alembic_config
from tests.service.api_bodies import CORRECTION, dump_body


def test_healthz(client):
    answer = client.get("/healthz")
    assert answer.status_code == 200 and answer.json() == {"status": "ok"}


def test_readyz_checks_the_database_and_the_schema_revision(client):
    ready = client.get("/readyz").json()
    assert ready["status"] == "ready" and ready["revision"] == ready["head"] == "0002"
    config = alembic_config()
    with client.app.state.db.writer.connect() as connection:
        config.attributes["connection"] = connection
        command.downgrade(config, "base")
    answer = client.get("/readyz")
    assert answer.status_code == 503
    assert answer.json()["status"] == "not_ready" and answer.json()["revision"] is None


def test_a_request_id_is_returned_and_taken_from_the_caller(client):
    made = client.get("/healthz").headers["X-Request-ID"]
    assert len(made) == 32
    assert client.get("/healthz", headers={"X-Request-ID": "l2-42"}).headers["X-Request-ID"] == "l2-42"
    assert client.get("/healthz", headers={"X-Request-ID": "bad id\t"}).headers["X-Request-ID"] != "bad id\t"
    refused = client.post("/v1/trajectories", json={}, headers={"X-Request-ID": "l2-43"})
    assert refused.json()["request_id"] == "l2-43"


def test_metrics_count_requests_dumps_rejections_and_solver_time(client):
    client.post("/v1/corrections", json=CORRECTION)
    client.post("/v1/dumps", json=dump_body("m", "coke"))
    client.post("/v1/dumps", json=dump_body("m2", "coke", batch_mass_kg=-1))
    text = client.get("/metrics").text
    assert 'burden_http_requests_total{method="POST",route="/v1/corrections",status="200"} 1.0' in text
    assert 'burden_http_request_duration_seconds_count{method="POST",route="/v1/dumps"} 2.0' in text
    assert 'burden_dumps_logged_total{material="coke"} 1.0' in text
    assert 'burden_inputs_rejected_total{reason="greater_than",route="/v1/dumps"} 1.0' in text
    assert 'burden_solver_seconds_count{stage="charge"} 1.0' in text
    assert 'burden_solver_seconds_count{stage="correction"} 2.0' in text
    assert "burden_dumps_in_log 1.0" in text


def test_unknown_routes_get_the_error_shape(client):
    answer = client.get("/v2/nothing")
    assert answer.status_code == 404 and answer.json()["detail"][0]["type"] == "not_found"
    assert client.delete("/v1/dumps").status_code == 405


def test_every_operation_is_documented_with_an_example_body(client):
    schema = client.get("/openapi.json").json()
    assert client.get("/docs").status_code == 200
    components = schema["components"]["schemas"]
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            assert operation.get("description") or operation.get("summary"), (method, path)
            body = operation.get("requestBody")
            if body:
                ref = body["content"]["application/json"]["schema"]["$ref"].split("/")[-1]
                assert components[ref].get("examples"), f"{method} {path} has no example body"
    assert set(schema["paths"]) == {"/v1/trajectories", "/v1/corrections", "/v1/corrections/table", "/v1/dumps",
                                    "/v1/dumps/{dump_id}", "/v1/dumps/{dump_id}/void",
                                    "/v1/dumps/{dump_id}/plot.png", "/v1/state", "/v1/furnace", "/healthz",
                                    "/readyz", "/metrics"}


@pytest.mark.parametrize("path", ["/v1/trajectories", "/v1/corrections", "/v1/corrections/table", "/v1/dumps"])
def test_the_documented_examples_are_accepted(client, path):
    schema = client.get("/openapi.json").json()
    ref = schema["paths"][path]["post"]["requestBody"]["content"]["application/json"]["schema"]["$ref"]
    example = schema["components"]["schemas"][ref.split("/")[-1]]["examples"][0]
    assert client.post(path, json=example).status_code in (200, 201)


def test_the_furnace_in_use_has_the_furnace_files_values(client):
    """As written, to the last digit: no 24.000000000000004 from a round trip through radians."""
    toml = tomllib.loads(resources.files("burden.model.data").joinpath("furnace_1080.toml").read_text())
    furnace = client.get("/v1/furnace").json()
    assert furnace["name"] == toml["name"] and furnace["source"] == "default"
    for table in ("geometry", "chute", "feeder"):
        for key, value in toml[table].items():
            assert furnace[table][key] == value, (table, key)
    for name, material in toml["materials"].items():
        assert furnace["materials"][name]["repose"] == material["repose"], name
    assert furnace["charging"]["gears"]["ore"] == toml["charging"]["ore"]
    assert furnace["chute"]["gears"] == toml["chute"]["gears"]
    assert furnace["charging"]["batch_mass_kg"] == toml["charging"]["batch_mass_kg"]
    assert furnace["materials"]["sinter"]["attenuation"]["fit_range_deg"] == [20.0, 45.0]
    assert furnace["geometric_stock_line_range_m"] == [-2.85, 14.3]  # H_h + H_s, 1.7 + 12.6 m
    assert furnace["charging"]["stock_line_range_m"] == toml["charging"]["stock_line_range_m"]
    assert furnace["charging"]["correction"] == toml["charging"]["correction"] == "eq12"
    assert furnace["state_key"] == client.get("/v1/state").json()["state_key"]

"""Slips that got a 200 or an answer that did not say what to fix: trajectory angles typed in
radians (API and CLI), a body sent without a JSON Content-Type, an integer too large for a float."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from burden.service.cli import app as cli
from burden.service.schemas import MATRIX_EXAMPLE
from tests.service.api_bodies import CORRECTION, TRAJECTORY, dump_body

RADIANS = [0.70, 0.73, 0.76]
HUGE = "9" * 400
"""A JSON integer of 400 digits: a number, but beyond any float (about 1.8e308)."""
BODIES = {
    "/v1/trajectories": TRAJECTORY,
    "/v1/corrections": CORRECTION,
    "/v1/corrections/table": {"stock_lines_m": [2.0, 3.0], "matrix": MATRIX_EXAMPLE},
    "/v1/dumps": dump_body("form-1", "coke"),
    "/v1/dumps/{dump_id}/void": {"reason": "logged twice"},
}
"""A valid body for every route that takes one."""


def refusal(answer) -> dict:
    assert answer.status_code == 422, answer.text
    [item] = answer.json()["detail"]
    return item


def test_trajectory_angles_in_radians_are_refused_like_a_matrix_in_radians(shared_client):
    item = refusal(shared_client.post("/v1/trajectories", json={**TRAJECTORY, "angles_deg": RADIANS}))
    assert item["field"] == "angles_deg" and "look like radians (0.7 rad is 40.1 deg)" in item["reason"]
    radians = {"ore": [{"gear": gear, "angle_deg": a, "rings": 3} for gear, a in zip((9, 8, 7), RADIANS)]}
    matrix = refusal(shared_client.post("/v1/corrections", json={**CORRECTION, "matrix": radians}))
    assert matrix["type"] == item["type"] and matrix["reason"] == item["reason"]


def test_one_small_angle_among_larger_ones_is_a_real_angle(shared_client):
    answer = shared_client.post("/v1/trajectories", json={**TRAJECTORY, "angles_deg": [1.0, 30.0, 40.0]})
    assert answer.status_code == 200, answer.text
    assert len(answer.json()["results"]) == 3


def test_cli_trajectory_angles_in_radians_exit_2_naming_angles():
    done = CliRunner().invoke(cli, ["trajectory", "--angles", "0.35,0.44,0.52"])
    assert done.exit_code == 2 and "Traceback" not in done.output
    assert "error: --angles:" in done.output and "look like radians (0.35 rad is 20.1 deg)" in done.output
    fine = CliRunner().invoke(cli, ["trajectory", "--angles", "1,30,40", "--json"])
    assert fine.exit_code == 0, fine.output
    assert len(json.loads(fine.output)["results"]) == 3


@pytest.mark.parametrize("content_type", ["application/x-www-form-urlencoded", "text/plain", None])
def test_every_body_without_a_json_content_type_is_refused_saying_so(shared_client, content_type):
    spec = shared_client.get("/openapi.json").json()["paths"]
    with_body = {path for path, ops in spec.items() for op in ops.values()
                 if "application/json" in op.get("requestBody", {}).get("content", {})}
    assert with_body == set(BODIES)
    headers = {} if content_type is None else {"content-type": content_type}
    for path, body in BODIES.items():
        answer = shared_client.post(path.replace("{dump_id}", "none-such"), content=json.dumps(body),
                                    headers=headers)
        item = refusal(answer)
        assert item["field"] == "Content-Type" and item["type"] == "content_type", path
        assert "send the body as JSON with Content-Type: application/json" in item["reason"], path
        assert f"(got {content_type or 'no Content-Type'})" in item["reason"], path
    assert shared_client.get("/v1/dumps").json()["dumps"] == []


def test_a_json_content_type_with_parameters_is_json(shared_client):
    answer = shared_client.post("/v1/trajectories", content=json.dumps(TRAJECTORY),
                                headers={"content-type": "application/json; charset=utf-8"})
    assert answer.status_code == 200, answer.text


@pytest.mark.parametrize("path, text", [
    ("/v1/trajectories", '{"material": "sinter", "stock_line_m": %s, "angles_deg": [30]}'),
    ("/v1/corrections", '{"stock_line_m": %s, "matrix": {"ore": [{"gear": 9, "angle_deg": 42.0, "rings": 3}]}}'),
    ("/v1/dumps", json.dumps(dump_body("huge-1", "coke")).replace('"stock_line_m": 1.6', '"stock_line_m": %s')),
], ids=["trajectories", "corrections", "dumps"])
@pytest.mark.parametrize("sign", ["", "-"], ids=["positive", "negative"])
def test_an_integer_too_large_for_a_float_is_out_of_range_not_text(shared_client, path, text, sign):
    assert "%s" in text
    item = refusal(shared_client.post(path, content=text % (sign + HUGE), headers={"content-type": "application/json"}))
    assert item["field"] == "stock_line_m"
    assert "out of range" in item["reason"] and "too large for a float" in item["reason"]
    assert "not text" not in item["reason"]


def test_text_for_a_number_still_says_to_send_a_number(shared_client):
    item = refusal(shared_client.post("/v1/dumps", json=dump_body("text-1", "coke", "1.6")))
    assert item["field"] == "stock_line_m" and item["reason"] == "must be a JSON number such as 3.0, not text"


def test_a_wrong_container_or_a_null_is_named_as_json_names_it(shared_client):
    """pydantic's "Input should be a valid dictionary or object to extract fields from" said neither
    what to send nor what was sent."""
    one_row = {"ore": [MATRIX_EXAMPLE["ore"][0]]}
    cases = [("/v1/corrections", {"stock_line_m": 3.0, "matrix": [1]}, "matrix", "object, not an array"),
             ("/v1/corrections", {"stock_line_m": 3.0, "matrix": {"ore": [[9, 42, 3]]}}, "matrix.ore[0]",
              "object, not an array"),
             ("/v1/corrections", {"stock_line_m": None, "matrix": one_row}, "stock_line_m",
              "number such as 3.0, not null"),
             ("/v1/corrections", {"stock_line_m": 3.0, "matrix": one_row, "scene": {"outputs": "angles"}},
              "scene.outputs", "array, not text"),
             ("/v1/trajectories", {**TRAJECTORY, "angles_deg": 30}, "angles_deg", "array, not a number"),
             ("/v1/dumps", dump_body("container-1", matrix={}), "matrix", "array, not an object"),
             ("/v1/dumps", [dump_body("container-2")], "body", "object, not an array")]
    for path, sent, field, reason in cases:
        item = refusal(shared_client.post(path, json=sent))
        assert (item["field"], item["reason"]) == (field, f"must be a JSON {reason}"), path


def test_a_range_or_choice_refusal_ends_with_the_value_it_got(shared_client):
    """pydantic's "Input should be less than or equal to 90" did not say what was sent."""
    first, *rest = MATRIX_EXAMPLE["coke"]
    dump = {**dump_body("echo-1", "coke", batch_mass_kg=-1, matrix=[{**first, "angle_deg": 95}, *rest]),
            "material": None}
    answer = shared_client.post("/v1/dumps", json=dump)
    assert {item["field"]: item["reason"] for item in answer.json()["detail"]} == {
        "material": "Input should be 'ore' or 'coke', got null",
        "batch_mass_kg": "Input should be greater than 0, got -1",
        "matrix[0].angle_deg": "Input should be less than or equal to 90, got 95"}
    item = refusal(shared_client.get("/v1/dumps", params={"limit": "1e3"}))
    assert item["reason"] == "Input should be a valid integer, unable to parse string as an integer, got '1e3'"


def test_a_type_refusal_names_what_was_sent_not_what_the_route_reads(shared_client):
    """A what-if reads "3.0" as 3.0, so its refusal of true must not say "not text"."""
    body = {**CORRECTION, "scene": {"outputs": ["angles", "ratio_profile"], "numerics": {"warmup_charges": True}}}
    first, *rest = MATRIX_EXAMPLE["coke"]
    dump_rings = dump_body("rings-1", "coke", matrix=[{**first, "rings": 3.0}, *rest])
    cases = [("/v1/corrections", body, "scene.numerics.warmup_charges", "integer such as 3, not true or false"),
             ("/v1/trajectories", {**TRAJECTORY, "stock_line_m": False}, "stock_line_m",
              "number such as 3.0, not true or false"),
             ("/v1/dumps", dump_rings, "matrix[0].rings", "integer such as 3, not a number with a decimal point")]
    for path, sent, field, reason in cases:
        item = refusal(shared_client.post(path, json=sent))
        assert (item["field"], item["reason"]) == (field, f"must be a JSON {reason}"), path

"""Bad input gets 422 with the field and the reason, never a 500, and never echoes a non-finite value.

FastAPI's default 422 echoes the submitted value; a NaN or an infinity then fails to serialise
and the client gets a 500. These tests send JSON ``NaN``, ``Infinity``, ``-Infinity`` and
``1e999`` (which parses as infinity) in every float field of every request.
"""

from __future__ import annotations

import copy
import json

import pytest

from burden.model.errors import shown
from burden.service.config import Settings
from burden.service.schemas import MATRIX_EXAMPLE
from tests.paper import WIDE_STOCK_LINES, furnace_file
from tests.service.api_bodies import CORRECTION, TRAJECTORY, dump_body, strict_json
from tests.service.conftest import make_client

NON_FINITE = ["NaN", "Infinity", "-Infinity", "1e999", "-1e999"]
SENTINEL = "__value__"
DUMP = dump_body("bad-1", "ore")
WITH_EFFECTS = {"scene": {"effects": {"attenuation": "constant", "constant_k": 0.8}}}

FLOAT_FIELDS = [
    ("/v1/trajectories", {**TRAJECTORY, **WITH_EFFECTS}, "stock_line_m"),
    ("/v1/trajectories", {**TRAJECTORY, **WITH_EFFECTS}, "angles_deg[2]"),
    ("/v1/trajectories", {**TRAJECTORY, **WITH_EFFECTS}, "scene.effects.constant_k"),
    ("/v1/corrections", {**CORRECTION, "reference_stock_line_m": 1.4, **WITH_EFFECTS}, "stock_line_m"),
    ("/v1/corrections", {**CORRECTION, "reference_stock_line_m": 1.4, **WITH_EFFECTS}, "reference_stock_line_m"),
    ("/v1/corrections", {**CORRECTION, **WITH_EFFECTS}, "matrix.ore[0].angle_deg"),
    ("/v1/corrections", {**CORRECTION, **WITH_EFFECTS}, "matrix.coke[5].angle_deg"),
    ("/v1/corrections", {**CORRECTION, **WITH_EFFECTS}, "scene.effects.constant_k"),
    ("/v1/dumps", DUMP, "stock_line_m"),
    ("/v1/dumps", DUMP, "batch_mass_kg"),
    ("/v1/dumps", DUMP, "matrix[1].angle_deg"),
]
OTHER_FIELDS = [  # non-finite numbers where no float belongs
    ("/v1/dumps", DUMP, "dump_id"), ("/v1/dumps", DUMP, "material"), ("/v1/dumps", DUMP, "matrix[0].rings"),
    ("/v1/dumps", DUMP, "matrix[0].gear"), ("/v1/trajectories", TRAJECTORY, "material"),
]


def parse_path(path: str) -> list:
    keys = []
    for part in path.replace("]", "").split("."):
        name, *indices = part.split("[")
        keys += [name] + [int(i) for i in indices]
    return keys


def with_value(body: dict, path: str, value) -> dict:
    body = copy.deepcopy(body)
    *parents, last = parse_path(path)
    node = body
    for key in parents:
        node = node.setdefault(key, {}) if isinstance(node, dict) else node[key]
    node[last] = value
    return body


def raw(body: dict, path: str, token: str) -> bytes:
    """``body`` as JSON text with ``token`` written verbatim at ``path``."""
    return json.dumps(with_value(body, path, SENTINEL)).replace(f'"{SENTINEL}"', token).encode()


def post_raw(client, path: str, content: bytes):
    return client.post(path, content=content, headers={"content-type": "application/json"})


def assert_refused(answer, field: str, status: int = 422) -> dict:
    assert answer.status_code == status, answer.text
    body = strict_json(answer.text)
    items = [i for i in body["detail"] if i["field"] == field]
    assert items, f"{field} not named in {body['detail']}"
    assert all("input" not in i for i in body["detail"])
    assert all(i["reason"] for i in body["detail"])
    return items[0]


@pytest.mark.parametrize("token", NON_FINITE)
@pytest.mark.parametrize("path, body, field", FLOAT_FIELDS + OTHER_FIELDS,
                         ids=lambda v: v if isinstance(v, str) else "")
def test_non_finite_numbers_are_refused_with_the_field(shared_client, path, body, field, token):
    item = assert_refused(post_raw(shared_client, path, raw(body, field, token)), field)
    if (path, body, field) in FLOAT_FIELDS:
        assert item["type"] == "finite_number"
    assert shared_client.get("/v1/dumps").json()["dumps"] == []


@pytest.mark.parametrize("path, body, field, value, kind", [
    ("/v1/trajectories", TRAJECTORY, "angles_deg[0]", 91, "less_than_equal"),
    ("/v1/trajectories", TRAJECTORY, "angles_deg[0]", -0.5, "greater_than_equal"),
    ("/v1/trajectories", TRAJECTORY, "angles_deg", [], "too_short"),
    ("/v1/trajectories", TRAJECTORY, "stock_line_m", 99.0, "invalid_input"),
    ("/v1/trajectories", TRAJECTORY, "stock_line_m", -3.0, "invalid_input"),
    ("/v1/trajectories", TRAJECTORY, "stock_line_m", "2.0m", "float_parsing"),
    ("/v1/trajectories", TRAJECTORY, "material", "sand", "unknown_name"),
    ("/v1/trajectories", TRAJECTORY, "scene.preset", "newest", "literal_error"),
    ("/v1/corrections", CORRECTION, "matrix.ore[0].angle_deg", 120, "less_than_equal"),
    ("/v1/corrections", CORRECTION, "matrix.ore[0].rings", 0, "greater_than_equal"),
    ("/v1/corrections", CORRECTION, "matrix.ore[0].rings", -2, "greater_than_equal"),
    ("/v1/corrections", CORRECTION, "matrix.ore[0].rings", 101, "less_than_equal"),
    ("/v1/corrections", CORRECTION, "matrix.ore[0].rings", 2.5, "int_from_float"),
    ("/v1/corrections", CORRECTION, "matrix.ore[1].gear", 9, "value_error"),  # repeated: named on matrix.ore
    ("/v1/corrections", CORRECTION, "matrix", {}, "value_error"),
    ("/v1/corrections", CORRECTION, "matrix.ore", [], "too_short"),
    ("/v1/corrections", CORRECTION, "reference_stock_line_m", 20.0, "invalid_input"),
    ("/v1/corrections", CORRECTION, "scene.outputs", ["everything"], "literal_error"),
    ("/v1/corrections", CORRECTION, "scene.outputs", [], "too_short"),
    ("/v1/corrections", CORRECTION, "scene.effects.landing", "sideways", "literal_error"),
    ("/v1/corrections", CORRECTION, "scene.effects.constant_k", 0, "greater_than"),
    ("/v1/corrections", CORRECTION, "scene.effects.coriolis", "maybe", "bool_parsing"),
    ("/v1/corrections", CORRECTION, "reference_stock_line_m", False, "float_type"),  # was 0 m
    ("/v1/corrections", CORRECTION, "matrix.ore[0].rings", True, "int_type"),  # was 1 ring
    ("/v1/corrections", CORRECTION, "matrix.ore[0].gear", True, "int_type"),
    ("/v1/corrections", {**CORRECTION, **WITH_EFFECTS}, "scene.effects.constant_k", True, "float_type"),
    ("/v1/trajectories", TRAJECTORY, "stock_line_m", True, "float_type"),
    ("/v1/trajectories", TRAJECTORY, "angles_deg[0]", False, "float_type"),
    ("/v1/dumps", DUMP, "batch_mass_kg", 0, "greater_than"),
    ("/v1/dumps", DUMP, "batch_mass_kg", -8800, "greater_than"),
    ("/v1/dumps", DUMP, "batch_mass_kg", 1e7, "less_than_equal"),
    ("/v1/dumps", DUMP, "matrix", [], "too_short"),
    ("/v1/dumps", DUMP, "matrix[0].rings", 0, "greater_than_equal"),
    ("/v1/dumps", DUMP, "matrix[0].angle_deg", 90.5, "less_than_equal"),
    ("/v1/dumps", DUMP, "material", "sinter", "literal_error"),
    ("/v1/dumps", DUMP, "dump_id", "a/b", "string_pattern_mismatch"),
    ("/v1/dumps", DUMP, "dump_id", "", "string_pattern_mismatch"),
    ("/v1/dumps", DUMP, "measured_at", "yesterday", "datetime_parsing"),
    ("/v1/dumps", DUMP, "measured_at", "2026-12-12T08:00:00", "timezone_aware"),
    ("/v1/dumps", DUMP, "measured_at", "0001-01-01T00:00:00+01:00", "datetime_range"),  # year 0 in UTC
    ("/v1/dumps", DUMP, "measured_at", "9999-12-31T23:59:59-01:00", "datetime_range"),  # year 10000 in UTC
    ("/v1/dumps", DUMP, "measured_at", 3, "string_type"),
    ("/v1/dumps", DUMP, "stock_line_m", "3.0", "float_type"),
    ("/v1/dumps", DUMP, "batch_mass_kg", True, "float_type"),
    ("/v1/dumps", DUMP, "matrix[0].gear", True, "int_type"),
    ("/v1/dumps", DUMP, "matrix[0].rings", 3.0, "int_type"),
    ("/v1/dumps", DUMP, "stock_line_m", 15.0, "invalid_input"),
])
def test_out_of_range_and_unknown_values_are_refused(shared_client, path, body, field, value, kind):
    named = {"matrix.ore[1].gear": "matrix.ore", "scene.outputs": "scene.outputs[0]"}
    if field == "scene.outputs" and not value:
        named.pop(field)
    item = assert_refused(shared_client.post(path, json=with_value(body, field, value)), named.get(field, field))
    assert item["type"] == kind


@pytest.mark.parametrize("dump_id", ["a/b", " ", "-first", "x" * 129])
def test_a_bad_dump_id_is_told_the_rule_in_words_in_a_body_and_in_a_path(shared_client, dump_id):
    rule = "must be 1 to 128 letters, digits and . _ : - (it appears in URLs), the first a letter or a digit"
    item = assert_refused(shared_client.post("/v1/dumps", json=dump_body(dump_id)), "dump_id")
    assert item["reason"] == f"{rule}, got {shown(dump_id)}"
    if "/" not in dump_id:
        item = assert_refused(shared_client.get(f"/v1/dumps/{dump_id}"), "dump_id")
        assert item["reason"] == f"{rule}, got {shown(dump_id)}"


def test_a_what_if_still_reads_a_number_written_as_text(shared_client):
    body = with_value(with_value(CORRECTION, "stock_line_m", "3.0"), "matrix.ore[0].rings", 3.0)
    assert shared_client.post("/v1/corrections", json=body).status_code == 200


TABLE = {"stock_lines_m": [1.4, 2.0], "matrix": MATRIX_EXAMPLE}


@pytest.mark.parametrize("path, body, field", [
    ("/v1/dumps", DUMP, "batch_mass_kg"), ("/v1/dumps", DUMP, "matrix[0].gear"),
    ("/v1/trajectories", TRAJECTORY, "stock_line_m"), ("/v1/corrections/table", TABLE, "stock_lines_m"),
    ("/v1/corrections", {**CORRECTION, **WITH_EFFECTS}, "scene.effects.constant_k"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_a_key_given_twice_is_refused_naming_it(shared_client, path, body, field):
    """json keeps the last of two values silently: a batch mass sent in t and then in kg is ambiguous."""
    value = body
    for key in parse_path(field):
        value = value[key]
    twice = raw(body, field, f'{json.dumps(value)}, "{parse_path(field)[-1]}": {json.dumps(value)}')
    item = assert_refused(post_raw(shared_client, path, twice), field)
    assert item["type"] == "duplicate_key" and "more than once" in item["reason"]
    assert shared_client.get("/v1/dumps").json()["dumps"] == []


@pytest.mark.parametrize("path, body, field, digits, kind", [
    ("/v1/trajectories", TRAJECTORY, "stock_line_m", "9" * 5000, "float_type"),  # "is out of range: too large ..."
    ("/v1/dumps", DUMP, "matrix[0].rings", "-" + "9" * 5000, "greater_than_equal"),
    ("/v1/corrections", CORRECTION, "matrix.ore[0].gear", "9" * 10_000, "less_than_equal"),
])
def test_an_integer_too_long_to_read_is_out_of_its_fields_range(shared_client, path, body, field, digits, kind):
    """Python reads at most 4,300 digits: the body failed whole, with advice for the server's code."""
    item = assert_refused(post_raw(shared_client, path, raw(body, field, digits)), field)
    assert item["type"] == kind


def test_an_unknown_material_lists_the_valid_ones(shared_client):
    item = assert_refused(shared_client.post("/v1/trajectories", json={**TRAJECTORY, "material": "sand"}), "material")
    assert set(item["valid"]) == {"coke", "ore", "pellet", "sinter"}


def test_a_gear_given_twice_is_named(shared_client):
    """As the model and the command line name it (``burden.model.charging.repeated_gears``): the
    whole list was written back, whatever its length."""
    ore = MATRIX_EXAMPLE["ore"] + [{**MATRIX_EXAMPLE["ore"][1], "angle_deg": 39.0}]
    item = assert_refused(shared_client.post("/v1/corrections", json={**CORRECTION, "matrix": {**MATRIX_EXAMPLE,
                                                                                                "ore": ore}}),
                          "matrix.ore")
    assert item["reason"].endswith("repeats gear number 8: give each gear once")


def test_an_unknown_effect_lists_the_valid_ones(shared_client):
    body = {**TRAJECTORY, "scene": {"effects": {"corriolis": True}}}
    item = assert_refused(shared_client.post("/v1/trajectories", json=body), "scene.effects.corriolis")
    assert item["type"] == "extra_forbidden" and "coriolis" in item["valid"]


@pytest.mark.parametrize("path, body", [("/v1/trajectories", TRAJECTORY), ("/v1/corrections", CORRECTION),
                                        ("/v1/dumps", DUMP)])
def test_a_misspelt_field_is_never_ignored(shared_client, path, body):
    misspelt = {**body, "stock_line": body["stock_line_m"]}
    item = assert_refused(shared_client.post(path, json=misspelt), "stock_line")
    assert item["type"] == "extra_forbidden" and "stock_line_m" in item["valid"]
    nested = with_value(body, "matrix", {"ore": [{"gear": 9, "angle": 42, "rings": 3}]}) if path == "/v1/corrections" \
        else with_value(body, "scene", {"effect": {}})
    if path != "/v1/dumps":
        answer = shared_client.post(path, json=nested)
        assert answer.status_code == 422 and any(i["type"] == "extra_forbidden" for i in answer.json()["detail"])


def test_a_stall_or_buried_tip_in_a_dump_is_a_422_naming_the_physics(tmp_path):
    settings = Settings(db=str(tmp_path / "burden.db"),
                        furnace_file=furnace_file(tmp_path / "furnace.toml", WIDE_STOCK_LINES))
    with make_client(settings) as client:
        item = assert_refused(client.post("/v1/dumps", json=dump_body("d", "coke", -1.0)), "matrix.gear_9")
        assert item["type"] == "physically_impossible" and "tip_buried" in item["reason"]
        assert client.get("/v1/dumps").json()["dumps"] == []


def test_a_stock_line_outside_the_operating_range_is_refused_with_the_likely_slip(shared_client):
    item = assert_refused(shared_client.post("/v1/dumps", json=dump_body("d", "coke", 12.0)), "stock_line_m")
    assert "outside this furnace's operating stock lines 0-6 m" in item["reason"]
    assert "did you mean 1.2 m?" in item["reason"]


def test_a_stock_line_in_mm_is_refused_with_the_fix_on_every_route(shared_client):
    item = assert_refused(shared_client.post("/v1/dumps", json=dump_body("d", "coke", 1600.0)), "stock_line_m")
    assert "did you mean 1.6 m?" in item["reason"]
    item = assert_refused(shared_client.post("/v1/trajectories", json={"material": "ore", "stock_line_m": 1600.0,
                                                                       "angles_deg": [40.0]}), "stock_line_m")
    assert "did you mean 1.6 m?" in item["reason"]


def test_a_dump_whose_heaps_would_bury_the_chute_is_a_422_and_nothing_is_logged(tmp_path):
    # four times the nominal batches at the zero stock line: the coke is laid (with warnings), the ore would pile
    # above the chute's suspension point
    with make_client(Settings(db=str(tmp_path / "burden.db"))) as client:
        coke = client.post("/v1/dumps", json=dump_body("big-coke", "coke", 0.0, batch_mass_kg=35200.0))
        assert coke.status_code == 201
        assert {"heap_above_stream", "stock_line_shortfall"} <= {w["kind"] for w in coke.json()["warnings"]}
        item = assert_refused(client.post("/v1/dumps", json=dump_body("big-ore", "ore", 0.0, batch_mass_kg=144000.0)),
                              "matrix.gear_5")
        assert item["type"] == "physically_impossible" and "above the chute's suspension point" in item["reason"]
        assert [d["dump_id"] for d in client.get("/v1/dumps").json()["dumps"]] == ["big-coke"]


@pytest.mark.parametrize("content", [b"{", b"[1, 2]", b"null", b'"text"', b"", b"\xff\xfe"])
def test_bodies_that_are_not_objects_are_refused(shared_client, content):
    answer = post_raw(shared_client, "/v1/dumps", content)
    assert answer.status_code == 422
    assert strict_json(answer.text)["detail"][0]["field"] == "body"


@pytest.mark.parametrize("content_type, named", [("application/json; charset=latin-1", True),
                                                 ("application/json; charset=UTF-8", False)])
def test_a_body_in_another_charset_is_told_to_come_as_utf8(shared_client, content_type, named):
    content = json.dumps({**TRAJECTORY, "material": "sint\u00e9r"}, ensure_ascii=False).encode("latin-1")
    answer = shared_client.post("/v1/trajectories", content=content, headers={"content-type": content_type})
    item = assert_refused(answer, "body")
    assert item["type"] == "json_invalid" and "byte 0xe9 at position" in item["reason"]
    assert "send the body as UTF-8" in item["reason"] and ("charset=latin-1" in item["reason"]) == named


def test_a_stock_line_out_of_the_furnace_keeps_the_models_message(shared_client):
    answer = shared_client.post("/v1/trajectories", json={**TRAJECTORY, "stock_line_m": 99})
    item = assert_refused(answer, "stock_line_m")
    assert item["model_field"] == "stock_line" and "between the chute's suspension point" in item["reason"]


def test_the_limit_of_the_dump_list_is_checked(shared_client):
    assert assert_refused(shared_client.get("/v1/dumps", params={"limit": 0}), "limit")
    assert assert_refused(shared_client.get("/v1/dumps", params={"limit": 10_000}), "limit")
    assert assert_refused(shared_client.get("/v1/dumps", params={"before": "x"}), "before")


def test_rejected_inputs_are_counted(client):
    client.post("/v1/trajectories", json={**TRAJECTORY, "stock_line_m": 99})
    metrics = client.get("/metrics").text
    assert 'burden_inputs_rejected_total{reason="invalid_input",route="/v1/trajectories"} 1.0' in metrics


def test_matrix_example_is_the_furnace_files():
    """The documented example is the paper's Sect. 3.4 matrix (O and C of Sect. 3.4.2)."""
    assert [g["angle_deg"] for g in MATRIX_EXAMPLE["ore"]] == [42, 40, 38, 35, 31]
    assert [g["rings"] for g in MATRIX_EXAMPLE["coke"]] == [3, 3, 3, 3, 2, 2]


def test_a_body_over_the_limit_is_a_413_declared_or_chunked(shared_client):
    limit = shared_client.app.state.settings.max_body_bytes
    big = b" " * (limit + 1)
    chunked = shared_client.post("/v1/dumps", content=iter([big[:1000], big[1000:]]),
                                 headers={"content-type": "application/json"})
    declared = post_raw(shared_client, "/v1/dumps", big)
    for answer in (chunked, declared):
        assert answer.status_code == 413 and answer.json()["detail"][0]["type"] == "body_too_large"
    assert post_raw(shared_client, "/v1/dumps", b" " * (limit - 2) + b"{}").status_code == 422

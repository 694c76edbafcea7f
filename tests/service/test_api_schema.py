"""Every key the service sends is declared in the OpenAPI schema of the answer it sends.

The answers are walked key by key against ``/openapi.json`` (``$ref``, unions, arrays, maps), for
every endpoint and every output, so that a level-2 integrator reading the schema misses nothing.
"""

from __future__ import annotations

import json

import pytest

from burden.service.config import Settings
from tests.service.api_bodies import CORRECTION, TRAJECTORY, dump_body
from tests.service.conftest import make_client

ALL_OUTPUTS = ["angles", "trajectories", "profile", "ratio_profile", "layers"]


def undeclared(value, schema: dict, components: dict, path: str = "$") -> list[str]:
    """JSON paths of the keys of ``value`` that ``schema`` does not declare."""
    if "$ref" in schema:
        return undeclared(value, components[schema["$ref"].rsplit("/", 1)[1]], components, path)
    alternatives = schema.get("anyOf") or schema.get("oneOf") or schema.get("allOf")
    if alternatives:
        if value is None:
            return []
        tried = [undeclared(value, s, components, path) for s in alternatives if s.get("type") != "null"]
        return min(tried, key=len)
    if isinstance(value, dict):
        properties, extra = schema.get("properties", {}), schema.get("additionalProperties", False)
        missing = []
        for key, item in value.items():
            if key in properties:
                missing += undeclared(item, properties[key], components, f"{path}.{key}")
            elif isinstance(extra, dict):
                missing += undeclared(item, extra, components, f"{path}.{key}")
            else:
                missing.append(f"{path}.{key}")
        return missing
    if isinstance(value, list):
        items = schema.get("items", {})
        return [p for i, item in enumerate(value) for p in undeclared(item, items, components, f"{path}[{i}]")]
    return []


@pytest.fixture
def checked(client):
    """``check(method, path, **request)``: the answer, after checking that its schema declares every key."""
    spec = client.get("/openapi.json").json()
    components = spec["components"]["schemas"]

    def check(method: str, path: str, template: str | None = None, **request):
        answer = client.request(method, path, **request)
        operation = spec["paths"][template or path][method.lower()]
        schema = operation["responses"][str(answer.status_code)]["content"]["application/json"]["schema"]
        body = answer.json()
        assert undeclared(body, schema, components) == [], (method, path, answer.status_code)
        return body

    return check


def test_every_key_of_every_answer_is_declared(checked):
    for material, line in (("coke", 1.6), ("ore", 1.7)):
        checked("POST", "/v1/dumps", json=dump_body(f"d-{material}", material, line))
    checked("POST", "/v1/dumps", json=dump_body("d-coke", "coke", 1.6))  # a retry, answered from the log
    assert checked("POST", "/v1/corrections", json={**CORRECTION, "scene": {"outputs": ALL_OUTPUTS}})["layers"]
    checked("POST", "/v1/corrections", json=CORRECTION)
    checked("POST", "/v1/corrections/table", json={"stock_lines_m": [1.4, 3.0], "matrix": CORRECTION["matrix"]})
    checked("POST", "/v1/trajectories", json={**TRAJECTORY, "points": True})
    checked("POST", "/v1/trajectories", json={**TRAJECTORY, "scene": {"effects": {"landing": "surface"}}})
    checked("GET", "/v1/dumps")
    assert checked("GET", "/v1/dumps/d-ore", "/v1/dumps/{dump_id}")["answer"]["ratio_profile"]
    checked("GET", "/v1/state")
    checked("GET", "/v1/furnace")
    checked("GET", "/healthz")
    checked("GET", "/readyz")


def test_every_key_of_the_error_answers_is_declared(checked):
    checked("POST", "/v1/dumps", content=json.dumps(dump_body("e-1", "coke", float("nan"))),
            headers={"Content-Type": "application/json"})
    checked("POST", "/v1/corrections", json={**CORRECTION, "stock_line_m": 99.0})
    checked("POST", "/v1/corrections", json={**CORRECTION, "scene": {"outputs": ["angles"], "colour": 1}})
    checked("POST", "/v1/dumps", json=dump_body("e-2", "coke"))
    checked("POST", "/v1/dumps", json=dump_body("e-2", "coke", 2.0))  # 409: another body
    checked("GET", "/v1/dumps/nowhere", "/v1/dumps/{dump_id}")


def test_the_headers_a_client_acts_on_are_declared(client):
    spec = client.get("/openapi.json").json()
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            if "503" in operation["responses"] and path != "/readyz":
                assert "Retry-After" in operation["responses"]["503"]["headers"], (method, path)
    for path in ("/v1/dumps", "/v1/dumps/{dump_id}/void"):
        declared = spec["paths"][path]["post"]["responses"]["201"]["headers"]["X-Idempotent-Replay"]
        assert declared["schema"]["enum"] == ["true", "false"]
    sent = [client.post("/v1/dumps", json=dump_body("h-1", "coke")).headers["X-Idempotent-Replay"] for _ in range(2)]
    assert sent == ["false", "true"]


def test_the_walk_finds_a_key_the_schema_does_not_declare():
    components = {"Row": {"properties": {"gear": {}}, "additionalProperties": False}}
    schema = {"properties": {"rows": {"items": {"$ref": "#/components/schemas/Row"}},
                             "map": {"additionalProperties": {"$ref": "#/components/schemas/Row"}},
                             "maybe": {"anyOf": [{"$ref": "#/components/schemas/Row"}, {"type": "null"}]}}}
    value = {"rows": [{"gear": 9}, {"gear": 8, "angle": 1}], "map": {"ore": {"rings": 3}},
             "maybe": {"gear": 1, "extra": 2}, "other": None}
    assert undeclared(value, schema, components) == ["$.rows[1].angle", "$.map.ore.rings", "$.maybe.extra",
                                                     "$.other"]


def test_the_page_limit_the_settings_give_is_declared(tmp_path):
    with make_client(Settings(db=str(tmp_path / "burden.db"), max_page=37)) as client:
        [limit] = [p for p in client.get("/openapi.json").json()["paths"]["/v1/dumps"]["get"]["parameters"]
                   if p["name"] == "limit"]
        assert limit["schema"]["minimum"] == 1 and limit["schema"]["maximum"] == 37
        refused = client.get("/v1/dumps", params={"limit": 38})
        assert refused.status_code == 422
        assert {k: refused.json()["detail"][0][k] for k in ("field", "type", "loc")} == {
            "field": "limit", "type": "less_than_equal", "loc": ["query", "limit"]}

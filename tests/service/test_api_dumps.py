"""The dump log in-process: 201 after commit, retries, conflicts, pages, details, plots, API key."""

from __future__ import annotations

import json
import sqlite3
import uuid

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from burden.service.config import Settings
from tests.service.api_bodies import charge_bodies, dump_body, strict_json
from tests.service.conftest import make_client

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def logged_rows(settings: Settings) -> list[tuple]:
    """The log read straight from the SQLite file, as an operator would with sqlite3."""
    with sqlite3.connect(settings.db) as connection:
        return connection.execute("SELECT seq, dump_id, request_json, answer_json FROM dumps ORDER BY seq").fetchall()


def test_a_dump_is_committed_before_it_is_answered(client, api_settings):
    answer = client.post("/v1/dumps", json=dump_body("c-1", "coke", 2.5))
    assert answer.status_code == 201, answer.text
    assert answer.headers["X-Idempotent-Replay"] == "false"
    body = answer.json()
    assert (body["dump_id"], body["seq"], body["material"]) == ("c-1", 1, "coke")
    assert [g["gear"] for g in body["gears"]] == [9, 8, 7, 6, 5, 4]
    assert all(g["corrected_angle_deg"] < g["angle_deg"] for g in body["gears"])  # 2.5 m is below 1.4 m
    assert body["ratio_profile"] is None  # coke on the initial bed: no ore on coke yet
    [(seq, dump_id, request, stored)] = logged_rows(api_settings)
    assert (seq, dump_id) == (1, "c-1")
    assert json.loads(stored) == body
    assert json.loads(request)["stock_line_m"] == 2.5


def test_the_ratio_profile_follows_each_ore_dump(client):
    answers = [client.post("/v1/dumps", json=b).json() for b in charge_bodies("r", 2)]
    assert [a["ratio_profile"] is not None for a in answers] == [False, True, False, True]
    ratio = answers[1]["ratio_profile"]
    assert len(ratio["r_m"]) == len(ratio["ore_fraction"]) == len(ratio["ore_to_coke"]) == len(ratio["r_over_R"])
    assert all(f is None or 0.0 <= f <= 1.0 for f in ratio["ore_fraction"])
    assert [s["name"] for s in answers[1]["diagnostics"]["stages"]] == ["correction", "charge", "ratio", "layers"]


def test_a_retry_gets_the_stored_answer_and_logs_nothing(client, api_settings):
    body = dump_body("once", "ore", 2.0, measured_at="2026-12-12T08:00:00Z")
    first = client.post("/v1/dumps", json=body)
    reordered = json.dumps(dict(reversed(list(body.items()))), indent=3)  # same body, other spelling
    retry = client.post("/v1/dumps", content=reordered, headers={"content-type": "application/json"})
    assert retry.status_code == 201
    assert retry.headers["X-Idempotent-Replay"] == "true"
    assert retry.content == first.content
    assert len(logged_rows(api_settings)) == 1
    assert 'burden_dump_retries_total 1.0' in client.get("/metrics").text


def test_a_stock_line_or_angle_of_minus_zero_is_logged_and_answered_as_zero(client, api_settings):
    """-0.0 was logged and echoed as -0.0, and listed as 0.0."""
    matrix = [{**row, "angle_deg": -0.0} if row["gear"] == 9 else row for row in dump_body("z", "ore")["matrix"]]
    answer = client.post("/v1/dumps", json=dump_body("zero", "ore", -0.0, matrix=matrix))
    assert answer.status_code == 201, answer.text
    assert answer.json()["stock_line_m"] == 0.0 and "-0.0" not in answer.text
    assert "-0.0" not in client.get("/v1/dumps/zero").text and "-0.0" not in json.dumps(logged_rows(api_settings))
    retry = client.post("/v1/dumps", json=dump_body("zero", "ore", 0.0, matrix=matrix))
    assert retry.status_code == 201 and retry.headers["X-Idempotent-Replay"] == "true"
    correction = client.post("/v1/corrections", json={"stock_line_m": -0.0, "matrix": {"ore": matrix}})
    assert correction.status_code == 200 and "-0.0" not in correction.text


def test_the_same_dump_id_with_another_body_is_a_409_with_the_reason(client, api_settings):
    client.post("/v1/dumps", json=dump_body("x", "coke", 2.0))
    answer = client.post("/v1/dumps", json=dump_body("x", "coke", 2.1, batch_mass_kg=9000.0))
    assert answer.status_code == 409
    item = answer.json()["detail"][0]
    assert item["field"] == "dump_id" and item["differing"] == ["batch_mass_kg", "stock_line_m"]
    assert "batch_mass_kg, stock_line_m" in item["reason"]
    assert len(logged_rows(api_settings)) == 1


def test_the_list_is_newest_first_and_pages_with_next_before(client):
    for body in charge_bodies("p", 3):
        assert client.post("/v1/dumps", json=body).status_code == 201
    page = client.get("/v1/dumps", params={"limit": 4}).json()
    assert [d["seq"] for d in page["dumps"]] == [6, 5, 4, 3]
    rest = client.get("/v1/dumps", params={"limit": 4, "before": page["next_before"]}).json()
    assert [d["seq"] for d in rest["dumps"]] == [2, 1] and rest["next_before"] is None
    assert page["dumps"][0]["dump_id"] == "p-2-ore"
    assert set(page["dumps"][0]) >= {"seq", "dump_id", "material", "stock_line_m", "batch_mass_kg", "logged_at"}


def test_one_dump_gives_its_request_and_answer(client):
    posted = client.post("/v1/dumps", json=dump_body("one", "coke", 1.8)).json()
    detail = client.get("/v1/dumps/one").json()
    assert detail["answer"] == posted
    assert detail["request"] == {**dump_body("one", "coke", 1.8), "measured_at": None}
    missing = client.get("/v1/dumps/none-such")
    assert missing.status_code == 404 and missing.json()["detail"][0]["type"] == "not_found"
    assert client.get("/v1/dumps/none-such/plot.png").status_code == 404


def test_the_plot_is_a_png_drawn_from_the_log(client):
    for body in charge_bodies("g", 1):
        client.post("/v1/dumps", json=body)
    answer = client.get("/v1/dumps/g-0-ore/plot.png")
    assert answer.status_code == 200 and answer.headers["content-type"] == "image/png"
    assert answer.content.startswith(PNG_MAGIC) and len(answer.content) > 10_000


def test_the_plot_replays_the_dump_it_draws(client, api_settings):
    """The plot's chain is recomputed from the log; it must find the angles that were answered."""
    from burden.service.db import Database
    from burden.service.schemas import DumpRequest

    for body in charge_bodies("q", 2):
        client.post("/v1/dumps", json=body)
    state, db = client.app.state.furnace_state, Database(api_settings.database_url())
    result = state.replay_for_plot(db, "q-1-coke")
    stored = client.get("/v1/dumps/q-1-coke").json()["answer"]["gears"]
    assert [g.corrected_angle for g in result.angles] == pytest.approx(
        [g["corrected_angle_deg"] * 3.141592653589793 / 180 for g in stored], rel=1e-12)
    assert result.trajectories is not None and result.layers is not None
    assert DumpRequest.model_validate(client.get("/v1/dumps/q-1-coke").json()["request"])
    db.dispose()


def test_with_an_api_key_a_dump_needs_it(tmp_path):
    settings = Settings(db=str(tmp_path / "k.db"), api_key="plant-key-123")
    with make_client(settings) as client:
        body = dump_body("k", "coke")
        for headers in ({}, {"X-API-Key": "wrong"}, {"X-API-Key": "plant-key-1234"}):
            refused = client.post("/v1/dumps", json=body, headers=headers)
            assert refused.status_code == 401 and refused.json()["detail"][0]["field"] == "X-API-Key"
        for twice in ([("X-API-Key", "plant-key-123"), ("X-API-Key", "wrong")],
                      [("X-API-Key", "wrong"), ("X-API-Key", "plant-key-123")]):  # not settled by their order
            refused = client.post("/v1/dumps", json=body, headers=twice)
            assert refused.status_code == 401 and "given 2 times" in refused.json()["detail"][0]["reason"]
        assert client.post("/v1/dumps", json=body, headers={"X-API-Key": "plant-key-123"}).status_code == 201
        assert client.get("/v1/dumps/k").status_code == 200  # reading needs no key
        assert client.post("/v1/corrections",
                           json={"stock_line_m": 2.0, "matrix": {"ore": body["matrix"]}}).status_code == 200


ANGLES = st.one_of(st.floats(20.0, 50.0), st.floats(0.0, 90.0))  # mostly where a chute works, but anywhere
GEAR_ROWS = st.lists(st.tuples(st.integers(0, 99), ANGLES, st.integers(1, 100)),
                     min_size=1, max_size=4, unique_by=lambda row: row[0])
DUMPS = st.fixed_dictionaries({
    "material": st.sampled_from(["ore", "coke"]),
    "stock_line_m": st.floats(-2.8, 14.0),
    "batch_mass_kg": st.floats(1e-3, 1e6),
    "matrix": GEAR_ROWS.map(lambda rows: [{"gear": g, "angle_deg": a, "rings": r} for g, a, r in rows]),
})


@given(body=DUMPS)
# The list replaces the profile's, which suppresses too_slow (a wall-clock check of the draws: tests/conftest.py).
@settings(max_examples=30, deadline=None,
          suppress_health_check=[*settings.default.suppress_health_check, HealthCheck.function_scoped_fixture])
def test_any_valid_dump_is_logged_or_refused_for_its_physics(shared_client, body):
    """Over the whole valid input box: 201 with finite numbers, or 422 naming the physics or the range."""
    body = {**body, "dump_id": f"prop-{uuid.uuid4().hex}"}
    logged = shared_client.get("/v1/state").json()["dumps_logged"]
    answer = shared_client.post("/v1/dumps", json=body)
    strict_json(answer.text)
    if answer.status_code == 201:
        assert (answer.json()["ratio_profile"] is None) if body["material"] == "coke" else True
        assert shared_client.get("/v1/state").json()["dumps_logged"] == logged + 1
        assert shared_client.post("/v1/dumps", json=body).content == answer.content
    else:
        assert answer.status_code == 422, answer.text
        assert answer.json()["detail"][0]["type"] in ("physically_impossible", "invalid_input")
        assert shared_client.get("/v1/state").json()["dumps_logged"] == logged


def test_the_same_instant_in_another_offset_is_a_retry_and_the_log_keeps_the_time_as_sent(client, api_settings):
    first = client.post("/v1/dumps", json=dump_body("tz", "coke", measured_at="2026-12-12T09:00:00+01:00"))
    assert first.status_code == 201 and first.json()["measured_at"] == "2026-12-12T09:00:00+01:00"
    retry = client.post("/v1/dumps", json=dump_body("tz", "coke", measured_at="2026-12-12T08:00:00Z"))
    assert retry.status_code == 201 and retry.headers["X-Idempotent-Replay"] == "true"
    assert retry.content == first.content
    later = client.post("/v1/dumps", json=dump_body("tz", "coke", measured_at="2026-12-12T08:00:01Z"))
    assert later.status_code == 409 and later.json()["detail"][0]["differing"] == ["measured_at"]
    assert client.get("/v1/dumps/tz").json()["request"]["measured_at"] == "2026-12-12T08:00:00Z"
    with sqlite3.connect(api_settings.db) as connection:
        assert connection.execute("SELECT measured_at FROM dumps").fetchall() == [("2026-12-12T09:00:00+01:00",)]


def test_a_dump_the_previous_release_logged_is_retried_and_shown_as_it_was_answered(client, api_settings):
    """The previous release (5d862a8) answered without the dump's and the gears' ``warnings`` and
    without ``diagnostics.models.correction``: its answers are not today's answer model."""
    client.post("/v1/dumps", json=dump_body("old", "coke"))
    with sqlite3.connect(api_settings.db) as connection:
        (text,) = connection.execute("SELECT answer_json FROM dumps").fetchone()
        answer = json.loads(text)
        del answer["warnings"], answer["diagnostics"]["models"]["correction"]
        for gear in answer["gears"]:
            del gear["warnings"]
        connection.execute("UPDATE dumps SET answer_json = ?", (json.dumps(answer, separators=(",", ":")),))
    retry = client.post("/v1/dumps", json=dump_body("old", "coke"))
    assert retry.status_code == 201 and retry.headers["X-Idempotent-Replay"] == "true"
    assert retry.json() == answer
    detail = client.get("/v1/dumps/old")
    assert detail.status_code == 200 and detail.json()["answer"] == answer


def test_a_retry_of_a_dump_an_earlier_version_logged_with_an_offset_is_still_a_retry(client, api_settings):
    """Earlier versions logged ``measured_at`` with the offset it was sent in, not in UTC."""
    client.post("/v1/dumps", json=dump_body("old-tz", "coke", measured_at="2026-12-12T08:00:00Z"))
    with sqlite3.connect(api_settings.db) as connection:
        (text,) = connection.execute("SELECT request_json FROM dumps").fetchone()
        as_before = json.loads(text) | {"measured_at": "2026-12-12T10:00:00+02:00"}
        connection.execute("UPDATE dumps SET request_json = ?, request_sha256 = 'earlier'", (json.dumps(as_before),))
    retry = client.post("/v1/dumps", json=dump_body("old-tz", "coke", measured_at="2026-12-12T10:00:00+02:00"))
    assert retry.status_code == 201 and retry.headers["X-Idempotent-Replay"] == "true"

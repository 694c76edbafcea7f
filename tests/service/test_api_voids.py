"""Voiding a mistaken dump: it stays in the log, the state is rebuilt without it, nothing is deleted."""

from __future__ import annotations

import shutil
import sqlite3

import httpx
import pytest

from burden.service.config import Settings
from burden.service.errors import StorageFault
from tests.paper import furnace_file
from tests.service.api_bodies import charge_bodies, dump_body
from tests.service.conftest import make_client

BURDEN = ("surface", "layers", "last_dump_id")
"""What /v1/state says of the burden itself (its counters say what the log holds)."""


def post_all(client, bodies):
    for body in bodies:
        assert client.post("/v1/dumps", json=body).status_code == 201, body["dump_id"]


def void(client, dump_id, reason="batch mass typed in t", **headers):
    return client.post(f"/v1/dumps/{dump_id}/void", json={"reason": reason}, headers=headers)


def burden(state: dict) -> dict:
    return {key: state[key] for key in BURDEN}


@pytest.fixture
def three(tmp_path):
    """d-1, d-2, d-3 (coke, ore, coke) logged, with a snapshot after every second dump."""
    with make_client(Settings(db=str(tmp_path / "v.db"), snapshot_every=2)) as client:
        post_all(client, [dump_body("d-1", "coke", 1.6), dump_body("d-2", "ore", 2.2), dump_body("d-3", "coke", 1.9)])
        yield client


def test_the_state_after_a_void_is_that_of_a_log_that_never_had_the_dump(three, tmp_path):
    voided = void(three, "d-2")
    assert voided.status_code == 201 and voided.headers["X-Idempotent-Replay"] == "false"
    assert voided.json()["seq"] == 2 and voided.json()["reason"] == "batch mass typed in t"
    with make_client(Settings(db=str(tmp_path / "never.db"))) as never:
        post_all(never, [dump_body("d-1", "coke", 1.6), dump_body("d-3", "coke", 1.9)])
        assert burden(three.get("/v1/state").json()) == burden(never.get("/v1/state").json())
    state = three.get("/v1/state").json()
    assert (state["dumps_logged"], state["dumps_voided"], state["last_seq"]) == (3, 1, 3)


def test_a_void_dump_is_still_shown_marked_void(three):
    void(three, "d-2")
    detail = three.get("/v1/dumps/d-2").json()
    assert detail["void"]["reason"] == "batch mass typed in t" and detail["void"]["voided_at"]
    assert detail["answer"]["dump_id"] == "d-2" and detail["request"]["material"] == "ore"
    assert three.get("/v1/dumps/d-1").json()["void"] is None
    listed = {d["dump_id"]: d["voided"] for d in three.get("/v1/dumps").json()["dumps"]}
    assert listed == {"d-1": False, "d-2": True, "d-3": False}


def test_voiding_is_idempotent_and_a_void_dump_is_not_charged_again(three):
    void(three, "d-2")
    again = void(three, "d-2")
    assert again.status_code == 201 and again.headers["X-Idempotent-Replay"] == "true"
    other = void(three, "d-2", reason="another reason")
    assert other.status_code == 409 and other.json()["detail"][0]["field"] == "reason"
    resent = three.post("/v1/dumps", json=dump_body("d-2", "ore", 2.2))
    assert resent.status_code == 409 and "voided" in resent.json()["detail"][0]["reason"]
    assert void(three, "d-9").status_code == 404
    blank = void(three, "d-1", reason="  ")
    assert blank.status_code == 422 and blank.json()["detail"][0]["type"] == "blank"
    assert "say why the dump is void" in blank.json()["detail"][0]["reason"]
    assert three.get("/v1/state").json()["dumps_voided"] == 1
    for control in ("\x00", "\x1b[2J", "\x7f"):
        refused = void(three, "d-1", reason=f"coke dump{control} logged as ore")
        assert refused.status_code == 422 and refused.json()["detail"][0]["type"] == "control_character"
    assert void(three, "d-3", reason="coke dump\tlogged as ore\n(the operator)").status_code == 201


def test_a_void_logged_before_its_state_rebuild_failed_is_caught_up_by_the_next_write(three, monkeypatch):
    """Simulated: the void commits and the rebuild's read then meets a storage fault (which no real
    fault here can be timed to do). Its retry, answered from the log, must not leave the void dump
    charged in the state that the next dumps are laid on."""
    state = three.app.state.furnace_state

    def read_fails(*_):
        raise StorageFault("database", "the storage of the dump log failed: disk I/O error")

    monkeypatch.setattr(state, "bed_before", read_fails)
    assert void(three, "d-3").status_code == 503
    monkeypatch.undo()
    retry = void(three, "d-3")
    assert retry.status_code == 201 and retry.headers["X-Idempotent-Replay"] == "true"
    after = three.get("/v1/state").json()
    assert (after["dumps_voided"], after["last_dump_id"]) == (1, "d-2")


def test_the_api_key_applies_to_a_void(tmp_path):
    with make_client(Settings(db=str(tmp_path / "k.db"), api_key="s3cret")) as client:
        post_all_keyed = [client.post("/v1/dumps", json=b, headers={"X-API-Key": "s3cret"})
                          for b in charge_bodies("k", 1)]
        assert all(a.status_code == 201 for a in post_all_keyed)
        assert void(client, "k-0-ore").status_code == 401
        assert void(client, "k-0-ore", **{"X-API-Key": "s3cret"}).status_code == 201


def test_snapshots_stay_correct_after_a_void(tmp_path):
    settings = Settings(db=str(tmp_path / "s.db"), snapshot_every=2)
    with make_client(settings) as client:
        post_all(client, charge_bodies("s", 3))  # six dumps: snapshots after 2, 4 and 6
        void(client, "s-1-coke")  # dump 3: the snapshots after 4 and 6 are stale, and dropped
        post_all(client, charge_bodies("t", 1))  # dumps 7 and 8: a snapshot after 8
        live = client.get("/v1/state").json()
    with sqlite3.connect(tmp_path / "s.db") as connection:
        # 4 and 6 were dropped with the void; the rebuild after it wrote 6 again, without dump 3
        assert [seq for (seq,) in connection.execute("SELECT seq FROM snapshots ORDER BY seq")] == [2, 6, 8]
    shutil.copy(tmp_path / "s.db", tmp_path / "scratch.db")
    with sqlite3.connect(tmp_path / "scratch.db") as connection:
        connection.execute("DELETE FROM snapshots")  # this copy replays every dump from the first
    for db in ("s.db", "scratch.db"):
        with make_client(Settings(db=str(tmp_path / db))) as restarted:
            assert restarted.get("/v1/state").json() == live, db


def test_a_material_charged_twice_in_a_row_is_a_warning(tmp_path):
    with make_client(Settings(db=str(tmp_path / "w.db"))) as client:
        first = client.post("/v1/dumps", json=dump_body("w-1", "coke", 1.6)).json()
        second = client.post("/v1/dumps", json=dump_body("w-2", "coke", 1.7)).json()
        assert first["warnings"] == []
        [warning] = second["warnings"]
        assert warning["kind"] == "charged_twice" and "dump w-1 before it was coke too" in warning["message"]
        void(client, "w-2")  # the state's last dump is w-1 again: coke after it is charged twice
        assert client.post("/v1/dumps", json=dump_body("w-3", "ore", 1.7)).json()["warnings"] == []


def test_the_process_gauges_show_the_latest_dump(tmp_path):
    with make_client(Settings(db=str(tmp_path / "g.db"))) as client:
        before = client.get("/metrics").text  # NaN, not 0: 0 would read as a dump at the 0 m stock line
        assert "burden_latest_stock_line_m NaN" in before and "burden_latest_gears_at_tilt_limit NaN" in before
        assert "burden_latest_corrected_angle_deg{" not in before
        post_all(client, [dump_body("g-1", "coke", 1.6), dump_body("g-2", "coke", 2.1)])
        void(client, "g-1")
        text = client.get("/metrics").text
        answer = client.get("/v1/dumps/g-2").json()["answer"]
    assert "burden_latest_stock_line_m 2.1" in text and "burden_dumps_voided 1.0" in text
    angle = answer["gears"][0]["corrected_angle_deg"]
    assert f'burden_latest_corrected_angle_deg{{gear="9",material="coke"}} {angle}' in text
    assert 'burden_dump_warnings_total{kind="charged_twice"} 1.0' in text
    assert "burden_latest_gears_at_tilt_limit 0.0" in text


def test_a_snapshot_survives_an_edit_of_the_default_matrix(tmp_path):
    edited = furnace_file(tmp_path / "f.toml", ("{ gear = 9, angle_deg = 42.0, rings = 3 }",
                                                "{ gear = 9, angle_deg = 42.5, rings = 3 }"))
    moved = furnace_file(tmp_path / "g.toml", ("throat_height_m = 1.7", "throat_height_m = 1.8"))
    keys = {}
    for name, path in (("default", None), ("edited", edited), ("moved", moved)):
        with make_client(Settings(db=str(tmp_path / f"{name}.db"), furnace_file=path)) as client:
            keys[name] = client.get("/v1/state").json()["state_key"]
    assert keys["edited"] == keys["default"] != keys["moved"]


def test_a_void_is_durable_across_a_kill_9(tmp_path):
    from burden.service.bench.server import running_server

    with running_server(tmp_path, snapshot_every=3) as server, httpx.Client(base_url=server.url, timeout=30) as c:
        post_all(c, charge_bodies("k", 3))
        assert void(c, "k-1-ore").status_code == 201
        before = c.get("/v1/state").json()
        server.kill9()
        server.start()
        assert c.get("/v1/state").json() == before
        assert c.get("/v1/dumps/k-1-ore").json()["void"]["reason"] == "batch mass typed in t"

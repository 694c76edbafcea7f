"""The burden state: rebuilt from the dump log at start; snapshots only shorten the replay."""

from __future__ import annotations

import sqlite3

from burden.model import Scene, default_furnace
from burden.service.config import Settings
from burden.service.db import Database
from burden.service.metrics import Metrics
from burden.service.state import DUMP_OUTPUTS, FurnaceState
from tests.service.api_bodies import charge_bodies, dump_body
from tests.service.conftest import make_client


def post_all(client, bodies):
    for body in bodies:
        assert client.post("/v1/dumps", json=body).status_code == 201


def fresh_state(settings: Settings, scene: Scene | None = None) -> tuple[FurnaceState, Database]:
    db = Database(settings.database_url())
    state = FurnaceState(default_furnace(), scene or Scene.build(outputs=DUMP_OUTPUTS), settings.snapshot_every,
                         Metrics())
    return state, db


def test_the_state_changes_with_each_dump(client):
    before = client.get("/v1/state").json()
    post_all(client, charge_bodies("s", 1))
    after = client.get("/v1/state").json()
    assert (before["dumps_logged"], after["dumps_logged"], after["last_dump_id"]) == (0, 2, "s-0-ore")
    assert [layer["kind"] for layer in after["layers"]["layers"]] == ["coke", "ore"]
    assert after["surface"]["z_m"] != before["surface"]["z_m"]
    assert len(after["surface"]["r_m"]) == len(after["surface"]["z_m"])


def test_after_a_restart_the_state_is_the_one_before(tmp_path):
    settings = Settings(db=str(tmp_path / "r.db"), snapshot_every=0)
    with make_client(settings) as client:
        post_all(client, charge_bodies("a", 3))
        before = client.get("/v1/state").json()
    with make_client(settings) as client:
        assert client.get("/v1/state").json() == before
        assert "burden_state_replayed_dumps 6.0" in client.get("/metrics").text
        post_all(client, charge_bodies("b", 1))
        assert client.get("/v1/state").json()["dumps_logged"] == 8


def test_a_snapshot_rebuild_equals_a_rebuild_from_scratch(tmp_path):
    settings = Settings(db=str(tmp_path / "s.db"), snapshot_every=4)
    with make_client(settings) as client:
        post_all(client, charge_bodies("c", 5))  # 10 dumps: snapshots after 4 and 8
        live = client.get("/v1/state").json()
    with sqlite3.connect(settings.db) as connection:
        assert [s for (s,) in connection.execute("SELECT seq FROM snapshots ORDER BY seq")] == [4, 8]
    from_snapshot, db = fresh_state(settings)
    assert from_snapshot.rebuild(db) == 2
    from_scratch, _ = fresh_state(settings.model_copy(update={"snapshot_every": 0}))
    from_scratch.key = "no snapshot has this key"
    assert from_scratch.rebuild(db) == 10
    assert from_snapshot.view.bed.to_dict() == from_scratch.view.bed.to_dict()
    assert from_snapshot.describe().layers.model_dump(mode="json") == live["layers"]
    db.dispose()


def test_a_stale_snapshot_where_the_next_dumps_goes_is_replaced_and_the_dump_logged(tmp_path):
    """A snapshot is a cache. One a tool left (the sqlite3 shell does not enforce foreign keys) under
    the seq and key of the next dump's snapshot made that dump's write fail on the snapshot's
    primary key, which was taken for a retry: 201 with a null body, and nothing logged."""
    settings = Settings(db=str(tmp_path / "t.db"), snapshot_every=1)
    with make_client(settings) as client:
        post_all(client, [dump_body("t-0", "coke")])
        with sqlite3.connect(settings.db) as connection:
            connection.execute("INSERT INTO snapshots (seq, state_key, created_at, bed_json) VALUES (2, ?, '', 'x')",
                               (client.app.state.furnace_state.key,))
        answer = client.post("/v1/dumps", json=dump_body("t-1", "ore"))
        assert answer.status_code == 201 and answer.headers["X-Idempotent-Replay"] == "false", answer.text
        assert answer.json()["dump_id"] == "t-1" and client.get("/v1/state").json()["dumps_logged"] == 2
    with sqlite3.connect(settings.db) as connection:
        assert connection.execute("SELECT bed_json FROM snapshots WHERE seq = 2").fetchone()[0] != "x"


def test_snapshots_of_another_furnace_or_scene_are_not_used(tmp_path):
    settings = Settings(db=str(tmp_path / "k.db"), snapshot_every=2)
    with make_client(settings) as client:
        post_all(client, charge_bodies("k", 2))
    other, db = fresh_state(settings, Scene.build(effects={"landing": "surface"}, outputs=DUMP_OUTPUTS))
    assert other.key != fresh_state(settings)[0].key
    assert other.rebuild(db) == 4  # replayed from the start, with its own scene
    with sqlite3.connect(settings.db) as connection:  # and a snapshot under its key written for next time
        keys = {k for (k,) in connection.execute("SELECT state_key FROM snapshots WHERE seq = 4")}
    assert other.key in keys
    db.dispose()

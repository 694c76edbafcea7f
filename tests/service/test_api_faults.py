"""Faults reported as faults: a damaged log and a failing disk are 503s with a reason and make
``/readyz`` fail, never 500s; a logged row or snapshot the replay cannot use is skipped and said."""

from __future__ import annotations

import errno
import json
import os
import resource
import sqlite3
import threading
from pathlib import Path

import httpx
import pytest

from burden.service.bench.server import running_server
from burden.service.config import Settings
from burden.service.db import fault_of
from burden.service.errors import LogBusy, LogCorrupt, StorageFault
from tests.log_pages import whole_log
from tests.service.api_bodies import charge_bodies, dump_body
from tests.service.conftest import make_client
from tests.service.test_api_start import corrupt, damage_wal_header

MAX_DUMPS_TO_FILL = 200
WAL_FRAME_HEADER = 24
"""Bytes before each page in a write-ahead log."""


@pytest.mark.parametrize("error, kind", [
    (sqlite3.OperationalError("disk I/O error"), StorageFault),
    (sqlite3.OperationalError("database or disk is full"), StorageFault),
    (sqlite3.DatabaseError("database disk image is malformed"), LogCorrupt),
    (sqlite3.OperationalError("database is locked"), LogBusy),
    (sqlite3.OperationalError("attempt to write a readonly database"), StorageFault),
    (sqlite3.OperationalError("no such table: dumps"), None),
    (ValueError("disk I/O error"), None),
])
def test_sqlite_errors_are_sorted_into_faults_and_errors_of_the_code(error, kind):
    """Errors made by hand carry no SQLite result code: they are sorted by their message."""
    assert fault_of(error) is kind


def test_a_read_that_meets_a_damaged_log_is_a_503_and_readiness_fails(tmp_path):
    settings = Settings(db=str(tmp_path / "burden.db"))
    with make_client(settings) as client:
        for body in charge_bodies("c", 8):
            assert client.post("/v1/dumps", json=body).status_code == 201
        with sqlite3.connect(settings.db) as connection:
            connection.execute("PRAGMA wal_checkpoint(TRUNCATE)")  # every page in the file itself
        corrupt(settings.db)
        # A pooled connection keeps the pages it has read; a new one reads the file as it now is.
        client.app.state.db.engine.dispose()
        answers = [client.get(f"/v1/dumps/{b['dump_id']}") for b in charge_bodies("c", 8)]
        answers.append(client.get("/v1/dumps", params={"limit": 1000}))
        assert {a.status_code for a in answers} <= {200, 503}
        damaged = [a for a in answers if a.status_code == 503]
        assert damaged, "the garbage was read without being noticed"
        item = damaged[0].json()["detail"][0]
        assert item["type"] == "log_corrupt" and "damaged" in item["reason"] and "Retry-After" not in damaged[0].headers
        ready = client.get("/readyz")
        assert ready.status_code == 503 and ready.json()["fault"]["kind"] == "log_corrupt"
        refused = client.post("/v1/dumps", json=dump_body("after", "coke"))
        assert refused.status_code == 503 and refused.json()["detail"][0]["type"] == "log_corrupt"


def test_a_disk_that_fails_writes_is_a_503_until_writes_succeed_again(tmp_path):
    """A real fault: the server's file size limit (RLIMIT_FSIZE, which binds root too) is lowered
    under the size its write-ahead log is growing to, so that SQLite's write fails with EFBIG
    ("disk I/O error"), as on a full or failing disk; then it is raised again."""
    with running_server(tmp_path) as server, httpx.Client(base_url=server.url, timeout=30) as http:
        assert http.post("/v1/dumps", json=dump_body("f-0", "coke")).status_code == 201
        sizes = [p.stat().st_size for p in (server.db_path, server.db_path.with_name("burden.db-wal"), server.log_path)]
        limit = max(sizes) + 256 * 1024
        limit_file_size(server, limit)
        bodies = [dump_body(f"f-{n}", ("ore", "coke")[n % 2], 1.5 + 0.05 * (n % 9))
                  for n in range(1, MAX_DUMPS_TO_FILL)]
        answers = []
        for body in bodies:
            answers.append(http.post("/v1/dumps", json=body))
            if answers[-1].status_code != 201:
                break
        failed = answers[-1]
        assert failed.status_code == 503, f"{len(answers)} dumps logged under a {limit} B limit: {failed.text}"
        item = failed.json()["detail"][0]
        assert item["type"] == "storage_fault" and "disk I/O error" in item["reason"]
        assert failed.headers["Retry-After"] == str(item["retry_after_s"]) and item["since"]
        ready = http.get("/readyz")
        assert ready.status_code == 503
        assert ready.json()["fault"]["kind"] == "storage_fault" and ready.json()["fault"]["since"] == item["since"]
        assert http.get("/v1/dumps").status_code == 200  # reads go on

        limit_file_size(server, resource.RLIM_INFINITY)
        assert http.get("/readyz").status_code == 503  # until a dump commits again
        retried = http.post("/v1/dumps", json=bodies[len(answers) - 1])
        assert retried.status_code == 201, retried.text
        assert http.get("/readyz").status_code == 200
        logged = [d["dump_id"] for d in whole_log(http)]
        assert sorted(logged) == sorted(["f-0"] + [b["dump_id"] for b in bodies[:len(answers)]])
        assert http.get("/v1/state").json()["dumps_logged"] == len(logged)


def limit_file_size(server, limit: int):
    """The largest file the server may write [B] (RLIMIT_FSIZE): a write past it fails with EFBIG."""
    resource.prlimit(server.process.pid, resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))


def test_a_void_that_commits_leaves_the_storage_fault_a_dump_still_meets(tmp_path):
    """A void writes one page of the write-ahead log, a dump three to ten: with the server's file
    size limit two pages past the log's end (its size: the log has not started afresh), a dump
    fails, a void fits, and the fault lasts until a dump commits."""
    with running_server(tmp_path, snapshot_every=0) as server, httpx.Client(base_url=server.url, timeout=30) as http:
        for body in charge_bodies("v", 3):
            assert http.post("/v1/dumps", json=body).status_code == 201
        wal = server.db_path.with_name("burden.db-wal")
        end, page_size = wal.stat().st_size, int.from_bytes(wal.read_bytes()[8:12], "big")
        assert server.log_path.stat().st_size < end // 2  # the server's log stays under the limit
        limit_file_size(server, end + 2 * (WAL_FRAME_HEADER + page_size))
        ore = dump_body("v-3-ore", "ore")
        refused_for_storage(http.post("/v1/dumps", json=ore), "disk I/O error")
        voided = http.post("/v1/dumps/v-0-coke/void", json={"reason": "logged twice"})
        assert voided.status_code == 201, voided.text
        assert http.get("/readyz").status_code == 503, "the void's one page cleared the fault a dump still meets"
        refused_for_storage(http.post("/v1/dumps", json=ore), "disk I/O error")
        limit_file_size(server, resource.RLIM_INFINITY)
        assert http.post("/v1/dumps", json=ore).status_code == 201
        assert http.get("/readyz").status_code == 200


def refused_for_storage(answer: httpx.Response, *words: str):
    assert answer.status_code == 503, answer.text
    item = answer.json()["detail"][0]
    assert item["type"] == "storage_fault" and all(word in item["reason"] for word in words), item


def put_a_file(folder: Path):
    folder.write_text("not the log's folder")


def put_a_symbolic_link_loop(folder: Path):
    folder.symlink_to(folder.name)


@pytest.mark.parametrize("put_in_its_place, words", [
    (None, "was removed or replaced"),
    (put_a_file, f"could not be reached ({os.strerror(errno.ENOTDIR)})"),
    (put_a_symbolic_link_loop, f"could not be reached ({os.strerror(errno.ELOOP)})"),
])
def test_a_log_moved_away_while_serving_refuses_dumps_until_it_is_back(tmp_path, put_in_its_place, words):
    """SQLite keeps writing to the files it has open wherever they went: the dumps it took while the
    log's folder was gone would be lost at the next start, so none is taken. A file where the folder
    was (the log's path is then "not a directory") was a 500 for dumps and /readyz; it and a loop of
    symbolic links there were said to be the log "removed or replaced"."""
    folder = tmp_path / "plant"
    with running_server(folder) as server, httpx.Client(base_url=server.url, timeout=30) as http:
        assert http.post("/v1/dumps", json=dump_body("m-0", "coke")).status_code == 201
        os.rename(folder, tmp_path / "moved")
        if put_in_its_place:
            put_in_its_place(folder)
        refused_for_storage(http.post("/v1/dumps", json=dump_body("m-1", "ore")), f"{server.db_path} {words}")
        ready = http.get("/readyz")
        assert ready.status_code == 503 and ready.json()["fault"]["kind"] == "storage_fault"
        if put_in_its_place:
            folder.unlink()
        os.rename(tmp_path / "moved", folder)
        assert http.post("/v1/dumps", json=dump_body("m-1", "ore")).status_code == 201
        assert http.get("/readyz").status_code == 200
        server.kill9()
        server.start()
        assert [d["dump_id"] for d in whole_log(http)] == ["m-0", "m-1"]


def test_a_write_ahead_log_removed_or_damaged_while_serving_refuses_dumps(tmp_path):
    with running_server(tmp_path / "removed") as removed, running_server(tmp_path / "damaged") as damaged:
        for server in (removed, damaged):
            assert httpx.post(f"{server.url}/v1/dumps", json=dump_body("w-0", "coke"), timeout=30).status_code == 201
        wal = removed.db_path.with_name("burden.db-wal")
        wal.unlink()
        refused_for_storage(httpx.post(f"{removed.url}/v1/dumps", json=dump_body("w-1", "ore"), timeout=30), str(wal))
        damage_wal_header(damaged.db_path)
        refused_for_storage(httpx.post(f"{damaged.url}/v1/dumps", json=dump_body("w-1", "ore"), timeout=30),
                            "header of the write-ahead log", "damaged")
        for server in (removed, damaged):
            assert httpx.get(f"{server.url}/readyz").json()["fault"]["kind"] == "storage_fault"


@pytest.mark.parametrize("replaced", [False, True])
def test_a_wal_index_removed_or_replaced_while_serving_refuses_dumps_until_a_restart(tmp_path, replaced):
    """The -shm (the wal-index) is where the programs on a log see each other's locks: this service's
    connections go on sharing the one they opened, but a program that opens the log once it is removed
    or replaced (as by copying files back) builds one of its own and does not see this service's write
    lock; a tool's write then overwrote two dumps answered 201 meanwhile. A restart builds a new one."""
    with running_server(tmp_path) as server, httpx.Client(base_url=server.url, timeout=30) as http:
        assert http.post("/v1/dumps", json=dump_body("s-0", "coke")).status_code == 201
        shm = tmp_path / "burden.db-shm"
        content = shm.read_bytes()
        shm.unlink()
        if replaced:
            shm.write_bytes(content)
        refused_for_storage(http.post("/v1/dumps", json=dump_body("s-1", "ore")), f"{shm} was removed or replaced",
                            "wal-index of its own")
        assert http.get("/readyz").json()["fault"]["kind"] == "storage_fault"
        server.restart()
        assert http.post("/v1/dumps", json=dump_body("s-1", "ore")).status_code == 201
        assert [d["dump_id"] for d in whole_log(http)] == ["s-0", "s-1"]


@pytest.mark.parametrize("linked, means", [
    ("burden.db", "opens the log by another name keeps a write-ahead log of its own"),
    ("burden.db-wal", "by a name whose write-ahead log this file is"),
    ("burden.db-shm", "by a name whose wal-index this file is"),
])
def test_a_second_name_given_to_a_log_file_while_serving_refuses_dumps_until_it_is_removed(tmp_path, linked, means):
    with running_server(tmp_path) as server, httpx.Client(base_url=server.url, timeout=30) as http:
        assert http.post("/v1/dumps", json=dump_body("l-0", "coke")).status_code == 201
        other = tmp_path / "other"
        os.link(tmp_path / linked, other)
        refused_for_storage(http.post("/v1/dumps", json=dump_body("l-1", "ore")), f"{tmp_path / linked} has 2 names",
                            means)
        assert http.get("/readyz").json()["fault"]["kind"] == "storage_fault"
        other.unlink()
        assert http.post("/v1/dumps", json=dump_body("l-1", "ore")).status_code == 201
        assert http.get("/readyz").status_code == 200


class Watched:
    """A lock that sets ``wanted`` when it is asked for, before it is taken."""

    def __init__(self, lock: threading.Lock, wanted: threading.Event):
        self.lock, self.wanted = lock, wanted

    def __enter__(self):
        self.wanted.set()
        return self.lock.__enter__()

    def __exit__(self, *exc):
        return self.lock.__exit__(*exc)


def write_wal_header(database: str, header: bytes):
    with open(database + "-wal", "r+b") as file:
        file.write(header)


def test_readyz_reads_a_write_ahead_log_header_that_looks_torn_again_under_the_dump_lock(client, api_settings,
                                                                                        monkeypatch):
    """Deterministic: the test holds the dump lock, as the writer does while SQLite starts the
    write-ahead log afresh, with the header half rewritten (its checkpoint number new, its checksums
    not yet), as a read may find it then. /readyz waits for the write to end and finds it sound,
    rather than noting a storage fault that would last until the next dump."""
    assert client.post("/v1/dumps", json=dump_body("t-0", "coke")).status_code == 201
    state, asked_or_answered, answers = client.app.state.furnace_state, threading.Event(), []
    writer = state.lock
    monkeypatch.setattr(state, "lock", Watched(writer, asked_or_answered))
    probe = threading.Thread(target=lambda: (answers.append(client.get("/readyz")), asked_or_answered.set()))
    sound = Path(api_settings.db + "-wal").read_bytes()[:32]
    with writer:
        write_wal_header(api_settings.db, sound[:12] + (int.from_bytes(sound[12:16], "big") + 1).to_bytes(4, "big"))
        probe.start()
        asked_or_answered.wait()
        assert not answers, f"/readyz answered from a torn header without the dump lock: {answers[0].json()}"
        write_wal_header(api_settings.db, sound)
    probe.join()
    assert answers[0].status_code == 200 and answers[0].json()["fault"] is None, answers[0].json()


def test_every_pool_connection_in_use_past_the_pools_timeout_is_a_503_not_a_500(client, monkeypatch):
    """As when as many requests as the pool has connections wait on a lock another program holds:
    here the test holds them all, with the pool's 30 s timeout cut (a private of SQLAlchemy's QueuePool)."""
    pool = client.app.state.db.engine.pool
    monkeypatch.setattr(pool, "_timeout", 0.05)
    held = [pool.connect() for _ in range(pool.size() + pool._max_overflow)]
    try:
        busy = client.get("/v1/dumps")
        assert busy.status_code == 503 and busy.headers["Retry-After"] == "1"
        [item] = busy.json()["detail"]
        assert item["type"] == "connections_busy" and item["field"] == "database"
        assert "pool's timeout" in item["reason"]
    finally:
        for connection in held:
            connection.close()
    assert client.get("/v1/dumps").status_code == 200


def test_a_row_or_snapshot_the_replay_cannot_use_is_skipped_logged_and_said_in_readyz(tmp_path):
    with running_server(tmp_path, snapshot_every=2) as server:
        for body in charge_bodies("old", 3):  # 6 dumps, snapshots after 2, 4 and 6
            assert httpx.post(f"{server.url}/v1/dumps", json=body, timeout=30).status_code == 201
    with sqlite3.connect(server.db_path) as connection:
        (row,) = connection.execute("SELECT request_json FROM dumps WHERE seq = 5").fetchone()
        newer = {**json.loads(row), "moisture_pct": 4.2}  # a field of a version that does not exist yet
        connection.execute("UPDATE dumps SET request_json = ? WHERE seq = 5", (json.dumps(newer),))
        (row,) = connection.execute("SELECT request_json FROM dumps WHERE seq = 3").fetchone()
        naive = {**json.loads(row), "measured_at": "2026-12-12T08:00:00"}  # as an earlier version logged it
        connection.execute("UPDATE dumps SET request_json = ? WHERE seq = 3", (json.dumps(naive),))
        connection.execute("UPDATE snapshots SET bed_json = '{\"cells\": \"many\"' WHERE seq = 6")
    server.start()
    try:
        ready = httpx.get(f"{server.url}/readyz").json()
        assert ready["status"] == "ready"
        replay = ready["replay"]
        assert (replay["from_seq"], replay["replayed"], replay["rows_skipped"]) == (4, 1, 1)
        assert replay["snapshots_refused"] == [6]
        assert replay["skipped"][0]["seq"] == 5 and "moisture_pct" in replay["skipped"][0]["reason"]
        events = {line.get("event") for line in server.log_lines()}
        assert {"replay_refused", "snapshot_refused"} <= events
        assert httpx.get(f"{server.url}/v1/state").json()["dumps_logged"] == 6
    finally:
        server.stop()


def test_a_dump_whose_write_failed_after_reaching_the_log_is_caught_up_and_retried_from_the_log(client, monkeypatch):
    """Simulated: the commit succeeds and the fault is raised after it (as when the disk reports an
    error for a write it did complete), which no real fault here can be timed to do."""
    state = client.app.state.furnace_state
    committed = state._commit

    def commit_then_fail(*args):
        committed(*args)
        raise StorageFault("database", "the storage of the dump log failed: disk I/O error")

    monkeypatch.setattr(state, "_commit", commit_then_fail)
    failed = client.post("/v1/dumps", json=dump_body("u-1", "coke"))
    assert failed.status_code == 503 and state.view.dumps_logged == 0
    monkeypatch.undo()
    assert client.post("/v1/dumps", json=dump_body("u-2", "ore")).status_code == 201
    assert client.get("/v1/state").json()["dumps_logged"] == 2  # u-1 was in the log: the state caught up
    retry = client.post("/v1/dumps", json=dump_body("u-1", "coke"))
    assert retry.status_code == 201 and retry.headers["X-Idempotent-Replay"] == "true"
    assert [d["dump_id"] for d in client.get("/v1/dumps").json()["dumps"]] == ["u-2", "u-1"]

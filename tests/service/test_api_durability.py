"""Durability against a real ``burden serve``: restarts rebuild the state from the log, and a
``kill -9`` under concurrent load loses no acknowledged dump and duplicates none."""

from __future__ import annotations

import itertools
import threading

import httpx

from burden.service.bench.server import running_server
from tests.log_pages import whole_log
from tests.service.api_bodies import charge_bodies, dump_body

CLIENTS = 4
ACKNOWLEDGED_BEFORE_KILL = 30
"""The kill comes once this many dumps are acknowledged, whatever the machine's speed."""
PATIENCE_S = 300
"""How long the load may take to reach that count: only a hung server exceeds it."""


def logged_ids(url: str) -> list[str]:
    with httpx.Client(base_url=url, timeout=30) as client:
        return [d["dump_id"] for d in whole_log(client)]


def test_after_a_restart_the_state_and_the_answers_are_the_ones_before(tmp_path):
    with running_server(tmp_path, snapshot_every=4) as server:
        answers = {b["dump_id"]: httpx.post(f"{server.url}/v1/dumps", json=b, timeout=30).content
                   for b in charge_bodies("r", 5)}
        before = httpx.get(f"{server.url}/v1/state").json()
        server.restart()
        assert httpx.get(f"{server.url}/v1/state").json() == before
        retry = httpx.post(f"{server.url}/v1/dumps", json=charge_bodies("r", 5)[3], timeout=30)
        assert retry.headers["X-Idempotent-Replay"] == "true" and retry.content == answers["r-1-ore"]
        replayed = [line for line in server.log_lines() if line.get("event") == "state_rebuilt"][-1]
        assert (replayed["dumps_logged"], replayed["replayed"], replayed["from_seq"]) == (10, 2, 8)


class Load:
    """``CLIENTS`` threads posting distinct dumps until the server goes away."""

    def __init__(self, url: str):
        self.url, self.acknowledged, self.attempted, self.answers = url, [], [], []
        self.lock, self.ids = threading.Lock(), itertools.count()
        self.enough = threading.Event()
        self.threads = [threading.Thread(target=self.post_until_gone) for _ in range(CLIENTS)]

    def body(self) -> dict:
        n = next(self.ids)
        return dump_body(f"load-{n}", ("coke", "ore")[n % 2], 1.5 + 0.1 * (n % 7))

    def post_until_gone(self):
        with httpx.Client(base_url=self.url, timeout=30) as client:
            while True:
                body = self.body()
                with self.lock:
                    self.attempted.append(body)
                try:
                    answer = client.post("/v1/dumps", json=body)
                except httpx.TransportError:
                    return
                with self.lock:
                    self.answers.append(answer.status_code)
                    if answer.status_code == 201:
                        self.acknowledged.append(body["dump_id"])
                        if len(self.acknowledged) >= ACKNOWLEDGED_BEFORE_KILL:
                            self.enough.set()


def test_kill_9_under_concurrent_load_loses_and_duplicates_nothing(tmp_path):
    with running_server(tmp_path, snapshot_every=10) as server:
        load = Load(server.url)
        for thread in load.threads:
            thread.start()
        reached = load.enough.wait(PATIENCE_S)
        server.kill9()
        for thread in load.threads:
            thread.join()
        assert reached, f"only {len(load.acknowledged)} dumps acknowledged in {PATIENCE_S} s"
        assert set(load.answers) == {201}, "every answered dump was acknowledged (no 'database is locked')"

        server.start()
        logged = logged_ids(server.url)
        assert len(logged) == len(set(logged)), "no dump is logged twice"
        assert set(load.acknowledged) <= set(logged), "no acknowledged dump is lost"
        assert set(logged) <= {b["dump_id"] for b in load.attempted}
        state = httpx.get(f"{server.url}/v1/state").json()
        assert state["dumps_logged"] == len(logged)

        for body in load.attempted:  # the level-2 system retries what it sent; nothing doubles
            assert httpx.post(f"{server.url}/v1/dumps", json=body, timeout=30).status_code == 201
        relogged = logged_ids(server.url)
        assert sorted(relogged) == sorted(b["dump_id"] for b in load.attempted)
        server.restart()
        assert httpx.get(f"{server.url}/v1/state").json()["dumps_logged"] == len(load.attempted)

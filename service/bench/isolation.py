"""``burden bench isolation``: how long a dump and ``/healthz`` take while costly what-ifs run.

Against a real ``burden serve`` (:mod:`burden.service.bench.server`) with its default settings:
first ``samples`` dumps and ``/healthz`` calls on an idle server, then the same while ``whatifs``
client threads keep posting a costly ``/v1/corrections`` (the Coriolis ODE, landing on the
burden surface, a charge with ratio and layers, 20 gears of 10 rings), each posting again as
soon as it is answered, or after the ``Retry-After`` of a 503 (``--no-retry-after``: at once,
as a client that ignores it would). Latencies are measured by the client over HTTP on the same
machine, whose two cores the clients share with the server. Bounded in count: it stops by itself.
"""

from __future__ import annotations

import statistics
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass

import httpx

from .server import running_server

COSTLY_WHATIF = {
    "stock_line_m": 2.0,
    "matrix": {m: [{"gear": 20 - i, "angle_deg": 22.0 + 2.0 * i, "rings": 10} for i in range(10)]
               for m in ("ore", "coke")},
    "scene": {"effects": {"coriolis": True, "landing": "surface"},
              "outputs": ["angles", "profile", "ratio_profile", "layers"]},
}
GEARS = [{"gear": 9, "angle_deg": 41.0, "rings": 3}, {"gear": 8, "angle_deg": 39.0, "rings": 3},
         {"gear": 7, "angle_deg": 37.0, "rings": 3}]
PAUSE_S = 0.1
"""Between two samples."""
SATURATION_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class Latency:
    """Milliseconds of a series of requests: median and worst."""

    median_ms: float
    worst_ms: float

    @classmethod
    def of(cls, seconds: list[float]) -> Latency:
        return cls(statistics.median(seconds) * 1000.0, max(seconds) * 1000.0)


@dataclass(frozen=True)
class Isolation:
    whatifs: int
    samples: int
    retry_after: bool
    idle_dump: Latency
    idle_healthz: Latency
    loaded_dump: Latency
    loaded_healthz: Latency
    whatif_answers: dict[int, int]


def timed(call) -> float:
    started = time.perf_counter()
    answer = call()
    answer.raise_for_status()
    return time.perf_counter() - started


def sample(client: httpx.Client, prefix: str, samples: int) -> tuple[list[float], list[float]]:
    """``samples`` dumps and ``/healthz`` calls, timed."""
    dumps, health = [], []
    for n in range(samples):
        body = {"dump_id": f"{prefix}-{n}", "material": "coke", "stock_line_m": 1.4 + 0.01 * (n % 20),
                "batch_mass_kg": 8800.0, "matrix": GEARS}
        dumps.append(timed(lambda body=body: client.post("/v1/dumps", json=body)))
        health.append(timed(lambda: client.get("/healthz")))
        time.sleep(PAUSE_S)
    return dumps, health


class Load:
    """``threads`` clients posting the costly what-if until :meth:`stop`."""

    def __init__(self, url: str, threads: int, retry_after: bool):
        self.url, self.retry_after, self.answers, self.lock = url, retry_after, Counter(), threading.Lock()
        self.done = threading.Event()
        self.threads = [threading.Thread(target=self.post_until_stopped) for _ in range(threads)]

    def post_until_stopped(self):
        with httpx.Client(base_url=self.url, timeout=300.0) as client:
            while not self.done.is_set():
                answer = client.post("/v1/corrections", json=COSTLY_WHATIF)
                with self.lock:
                    self.answers[answer.status_code] += 1
                if self.retry_after and answer.status_code == 503:
                    self.done.wait(float(answer.headers["Retry-After"]))

    def __enter__(self):
        for thread in self.threads:
            thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        for thread in self.threads:
            thread.join()


def wait_saturated(client: httpx.Client):
    """Until the server's what-if executor is full (its metrics say so)."""
    deadline = time.monotonic() + SATURATION_TIMEOUT_S
    while time.monotonic() < deadline:
        if client.get("/metrics").text.count('burden_service_faults_total{kind="what_ifs_busy"}'):
            return
        time.sleep(0.05)
    raise RuntimeError("the what-if executor never filled up")


def run(whatifs: int = 24, samples: int = 30, retry_after: bool = True) -> Isolation:
    with tempfile.TemporaryDirectory() as folder, running_server(folder) as server, \
            httpx.Client(base_url=server.url, timeout=300.0) as client:
        idle = sample(client, "idle", samples)
        with Load(server.url, whatifs, retry_after) as load:
            wait_saturated(client)
            loaded = sample(client, "loaded", samples)
        return Isolation(whatifs, samples, retry_after, Latency.of(idle[0]), Latency.of(idle[1]), Latency.of(loaded[0]),
                         Latency.of(loaded[1]), dict(load.answers))


def table(result: Isolation) -> str:
    answered = ", ".join(f"{n} answered {status}" for status, n in sorted(result.whatif_answers.items()))
    rows = [("a dump (POST /v1/dumps)", result.idle_dump, result.loaded_dump),
            ("GET /healthz", result.idle_healthz, result.loaded_healthz)]
    honour = "after Retry-After" if result.retry_after else "at once, ignoring Retry-After"
    lines = [(f"{result.samples} samples each, idle and while {result.whatifs} clients post costly what-ifs, "
              f"again {honour} ({answered})"),
             f"{'':26} {'idle median':>12} {'worst':>8} {'loaded median':>14} {'worst':>8}  [ms]"]
    lines += [f"{name:26} {idle.median_ms:12.1f} {idle.worst_ms:8.1f} {loaded.median_ms:14.1f} {loaded.worst_ms:8.1f}"
              for name, idle, loaded in rows]
    return "\n".join(lines)

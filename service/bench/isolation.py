"""``burden bench isolation``: how long a dump and ``/healthz`` take while costly what-ifs run.

Against a real ``burden serve`` (:mod:`burden.service.bench.server`) with its default settings:
first ``samples`` dumps and ``/healthz`` calls on an idle server, then the same while ``whatifs``
client threads keep posting a costly ``/v1/corrections`` (the Coriolis ODE, landing on the
burden surface, a charge with ratio and layers, the furnace's 9 gears of 21 rings for each
material: about 590 units, as 11 rings were while each ring slid down the chute on its own), each
posting again as soon as it is answered, or after the ``Retry-After`` of a 503 (``--no-retry-after``: at once,
as a client that ignores it would). Latencies are measured by the client over HTTP on the same
machine, whose two cores the clients share with the server. Bounded in count: it stops by itself.

The loaded samples are taken once the server's what-if executor is full (it has refused a
what-if with 503), so there must be more clients than it holds: ``BURDEN_WHATIF_WORKERS`` plus
``BURDEN_WHATIF_QUEUE`` at their defaults (2 + 8), plus one. Fewer are refused at once
(:func:`check_clients`), before a server is started.
"""

from __future__ import annotations

import statistics
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass

import httpx

from burden.model.errors import BurdenError

from .server import running_server

COSTLY_WHATIF = {
    "stock_line_m": 2.0,
    "matrix": {m: [{"gear": 9 - i, "angle_deg": 40.0 - 2.0 * i, "rings": 21} for i in range(9)]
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


def executor_capacity() -> tuple[int, int]:
    """The what-if workers and queue of the server the bench starts: the settings' defaults."""
    from ..config import Settings

    fields = Settings.model_fields
    return fields["whatif_workers"].default, fields["whatif_queue"].default


def check_clients(whatifs: int, workers: int, queue: int):
    """Refuse ``whatifs`` clients that cannot fill an executor of ``workers`` and ``queue``: each
    client has one what-if at a time, so it takes ``workers + queue + 1`` of them to get a 503."""
    least = workers + queue + 1
    if whatifs < least:
        raise BurdenError("--whatifs", f"{whatifs} clients cannot fill the server's what-if executor ({workers} "
                                       f"running and {queue} waiting: BURDEN_WHATIF_WORKERS and BURDEN_WHATIF_QUEUE "
                                       "at their defaults), and the loaded samples are taken once it is full and "
                                       f"refuses what-ifs with 503; give at least {least}")


def check_whatif(client: httpx.Client):
    """The costly what-if answered 200 once, before anything is timed (and as a warm-up): a what-if
    the model refuses would be a cheap 422, and the bench would measure nothing."""
    answer = client.post("/v1/corrections", json=COSTLY_WHATIF)
    if answer.status_code != 200:
        raise BurdenError("bench isolation", f"the bench's costly what-if is answered {answer.status_code}, not "
                                             f"200, by this server's furnace: {answer.text[:500]}")


def wait_saturated(client: httpx.Client, whatifs: int):
    """Until the server's what-if executor is full (its metrics say so)."""
    deadline = time.monotonic() + SATURATION_TIMEOUT_S
    while time.monotonic() < deadline:
        if client.get("/metrics").text.count('burden_service_faults_total{kind="what_ifs_busy"}'):
            return
        time.sleep(0.05)
    raise BurdenError("--whatifs", f"the server's what-if executor did not fill up within "
                                   f"{SATURATION_TIMEOUT_S:.0f} s of {whatifs} clients posting what-ifs (the machine "
                                   "may be busy); give more clients")


def run(whatifs: int = 24, samples: int = 30, retry_after: bool = True) -> Isolation:
    """The bench, for ``burden bench isolation``; too few clients, a server that does not start
    (:class:`ServerNotReady`) and an executor that does not fill up are a :class:`BurdenError`."""
    workers, queue = executor_capacity()
    check_clients(whatifs, workers, queue)
    return measure(whatifs, samples, retry_after, workers, queue)


def measure(whatifs: int, samples: int, retry_after: bool, workers: int, queue: int) -> Isolation:
    with tempfile.TemporaryDirectory() as folder, \
            running_server(folder, whatif_workers=workers, whatif_queue=queue) as server, \
            httpx.Client(base_url=server.url, timeout=300.0) as client:
        check_whatif(client)
        idle = sample(client, "idle", samples)
        with Load(server.url, whatifs, retry_after) as load:
            wait_saturated(client, whatifs)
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

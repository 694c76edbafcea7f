"""Speed and memory targets (``burden bench speed``), measured side by side in one run.

Each target is a figure of this release and, where the previous release can measure the same
figure (``--previous`` names its ``burden``), that release's figure measured in the same run,
interleaved round by round, with the ratio between them:
- the correction stage and the charge stage on the two servers' own stage clocks (the
  ``diagnostics`` of their answers): at least 4x and 2x faster than the previous release;
- a correction table across 1,000 stock lines: per line under a tenth of a single correction;
- ``/v1/corrections`` with angles only at no more than 2x the median of ``/healthz``, with the
  ratio profile at no more than 6x;
- the resident size of ``burden serve`` after 10,000 logged dumps within 1.5x of its size after 100.
"""

from __future__ import annotations

import statistics
import tempfile
from collections import defaultdict
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass

import httpx
import numpy as np
import psutil
from tqdm import tqdm

from burden.model import BurdenChain, Scene, default_furnace

from ..schemas import MATRIX_EXAMPLE
from .harness import Timing, format_seconds, time_calls
from .server import running_server

STOCK_LINE = 3.0
TABLE_LINES = 1000
CORRECTION_BODY = {"stock_line_m": STOCK_LINE, "matrix": MATRIX_EXAMPLE}
RATIO_BODY = {**CORRECTION_BODY, "scene": {"outputs": ["angles", "ratio_profile"]}}
BATCH_KG = {"coke": 8800.0, "ore": 36000.0}


@dataclass(frozen=True)
class Target:
    """One target: the figure reached, its limit, and the previous release's same figure.

    ``higher_is_better`` for speed-ups; ``previous`` is None where the previous release cannot
    measure the figure (or was not given).
    """

    name: str
    measured: str
    value: float | None
    limit: float
    unit: str
    higher_is_better: bool = False
    previous: float | None = None

    @property
    def measured_here(self) -> bool:
        return self.value is not None and np.isfinite(self.value)

    @property
    def verdict(self) -> str:
        if not self.measured_here:
            return "not measured (no previous release given)"
        met = self.value >= self.limit if self.higher_is_better else self.value <= self.limit
        return "met" if met else "MISSED"


def _median(values: Sequence[float]) -> float:
    return statistics.median(values) if values else float("nan")


def model_targets(rounds: int) -> tuple[list[Target], dict[str, Timing]]:
    """In-process: the correction of the 11-gear matrix, a charge on the online bed, and a
    correction table of :data:`TABLE_LINES` stock lines against single corrections."""
    config = default_furnace()
    angles = BurdenChain(config, Scene.build(outputs=("angles",)))
    charge = BurdenChain(config, Scene.build(outputs=("angles", "ratio_profile")))
    bed = charge.run(STOCK_LINE).bed
    lines = np.linspace(config.stock_line_range[0], config.stock_line_range[1], TABLE_LINES)
    names = ("correction of the 11-gear matrix (BurdenChain.run, angles)",
             "charge with ratio on the online bed (120 cells)",
             f"correction table of {TABLE_LINES} stock lines")
    # The table and the single correction side by side, round by round: their ratio is the target.
    timings = time_calls({names[0]: lambda: angles.run(STOCK_LINE),
                          names[2]: lambda: angles.correction_table(lines)}, rounds=rounds)
    timings.update(time_calls({names[1]: lambda: charge.run(STOCK_LINE, bed=bed)}, rounds=rounds))
    per_line = timings[names[2]].median / TABLE_LINES / timings[names[0]].median
    return [Target("correction table, per stock line against one correction", names[2], per_line, 0.1, "x")], timings


def _stage_seconds(answer: dict) -> dict[str, float]:
    return {s["name"]: s["seconds"] for s in answer["diagnostics"]["stages"]}


def _dump(i: int) -> dict:
    """Coke then ore, the stock line wandering between 1.4 and 2.4 m."""
    material = ("coke", "ore")[i % 2]
    stock_line = 1.4 + 0.5 * (1 + ((i // 2) % 7 - 3) / 3)
    return {"dump_id": f"bench-{i:06d}", "material": material, "stock_line_m": round(stock_line, 3),
            "batch_mass_kg": BATCH_KG[material], "matrix": MATRIX_EXAMPLE[material]}


def _ok(response: httpx.Response) -> httpx.Response:
    response.raise_for_status()
    return response


class Servers:
    """This release's ``burden serve`` and, optionally, the previous release's, each with a client."""

    def __init__(self, stack: ExitStack, previous: list[str] | None):
        def started(name: str, command: list[str] | None):
            server = stack.enter_context(running_server(stack.enter_context(tempfile.TemporaryDirectory()),
                                                        command=command))
            return name, server, stack.enter_context(httpx.Client(base_url=server.url, timeout=60.0))

        self.each = [started("current", None)] + ([started("previous", previous)] if previous else [])

    def interleaved(self, rounds: int, requests: dict[str, Callable[[httpx.Client, int], httpx.Response]]):
        """Every request on every server, round by round: ``{(server, request): [answers]}``."""
        answers = defaultdict(list)
        for i in range(rounds):
            for name, _, client in self.each:
                for request, send in requests.items():
                    answers[(name, request)].append(send(client, i))
        return answers


def stage_clock_targets(servers: Servers, rounds: int) -> list[Target]:
    """The correction and charge stages as each server clocks them, on the same requests."""
    answers = servers.interleaved(rounds, {
        "angles": lambda c, i: _ok(c.post("/v1/corrections", json=CORRECTION_BODY)),
        "what-if": lambda c, i: _ok(c.post("/v1/corrections", json=RATIO_BODY)),
        "dump": lambda c, i: _ok(c.post("/v1/dumps", json=_dump(i))),
    })

    def clock(server: str, request: str, stage: str) -> float | None:
        if (server, request) not in answers:
            return None
        return _median([_stage_seconds(a.json())[stage] for a in answers[(server, request)]])

    targets = []
    for request, stage, limit, what in (("angles", "correction", 4.0, "correction stage, angles only"),
                                        ("dump", "charge", 2.0, "charge stage of a dump, on the service's bed"),
                                        ("what-if", "charge", 2.0, "charge stage of a ratio what-if (warm-ups)")):
        current, previous = clock("current", request, stage), clock("previous", request, stage)
        speedup = previous / current if previous else None
        targets.append(Target(f"{what}: speed-up over the previous release",
                              f"{format_seconds(current)} a {stage}, server clock", speedup, limit, "x",
                              higher_is_better=True, previous=previous))
    return targets


def http_targets(servers: Servers, rounds: int) -> tuple[list[Target], dict[str, Timing]]:
    """``/healthz`` and ``/v1/corrections`` on each server, interleaved, as a client times them."""
    timings = {}
    for name, _, client in servers.each:
        timings.update(time_calls({f"{name}: GET /healthz": lambda c=client: _ok(c.get("/healthz")),
                                   f"{name}: POST /v1/corrections, angles":
                                       lambda c=client: _ok(c.post("/v1/corrections", json=CORRECTION_BODY)),
                                   f"{name}: POST /v1/corrections, ratio_profile":
                                       lambda c=client: _ok(c.post("/v1/corrections", json=RATIO_BODY))},
                                  rounds=rounds))

    def ratio(name: str, request: str) -> float | None:
        if f"{name}: GET /healthz" not in timings:
            return None
        return timings[f"{name}: POST /v1/corrections, {request}"].median / timings[f"{name}: GET /healthz"].median

    targets = [Target(f"/v1/corrections {request} vs /healthz", "median ratio", ratio("current", request), limit, "x",
                      previous=ratio("previous", request))
               for request, limit in (("angles", 2.0), ("ratio_profile", 6.0))]
    return targets, timings


def memory_target(servers: Servers, dumps: int, progress: bool = True) -> list[Target]:
    """Resident size of each ``burden serve`` after 100 and after ``dumps`` logged dumps."""
    sizes: dict[str, dict[int, float]] = defaultdict(dict)
    processes = {name: psutil.Process(server.process.pid) for name, server, _ in servers.each}
    offset = 1_000_000  # dump ids apart from the stage-clock dumps already logged
    for i in tqdm(range(dumps), desc="dumps", unit="dump", disable=not progress or None):
        for name, _, client in servers.each:
            _ok(client.post("/v1/dumps", json=_dump(offset + i)))
            if i + 1 in (100, dumps):
                sizes[name][i + 1] = processes[name].memory_info().rss / 2**20

    def grown(name: str) -> float | None:
        return sizes[name][dumps] / sizes[name][100] if name in sizes else None

    current = sizes["current"]
    return [Target(f"resident size after {dumps:,} dumps vs after 100",
                   f"{current[100]:.1f} MiB -> {current[dumps]:.1f} MiB", grown("current"), 1.5, "x",
                   previous=grown("previous"))]


def run(quick: bool, previous: list[str] | None = None,
        progress: bool = True) -> tuple[list[Target], dict[str, Timing]]:
    """Every target; ``previous`` is the previous release's ``burden`` command, if given."""
    rounds = 7 if quick else 25
    targets, timings = model_targets(rounds)
    with ExitStack() as stack:
        servers = Servers(stack, previous)
        targets += stage_clock_targets(servers, rounds * 2)
        reached, measured = http_targets(servers, rounds)
        targets += reached
        timings.update(measured)
        targets += memory_target(servers, 1_000 if quick else 10_000, progress)
    return targets, timings


def table(targets: list[Target], timings: dict[str, Timing]) -> str:
    lines = [f"{'measured':<62} {'median':>9} {'IQR':>21} {'runs':>5}"]
    for name, t in timings.items():
        lines.append(f"{name:<62} {format_seconds(t.median):>9} "
                     f"{format_seconds(t.q1) + '-' + format_seconds(t.q3):>21} {t.runs:>5}")
    lines += ["", f"{'target':<84} {'reached':>9} {'limit':>8} {'previous':>12}  verdict"]
    for t in targets:
        sign = ">=" if t.higher_is_better else "<="
        previous = "-" if t.previous is None else (format_seconds(t.previous) if t.higher_is_better
                                                   else f"{t.previous:.3g} {t.unit}")
        value = f"{t.value:>7.3g}" if t.measured_here else f"{'-':>7}"
        lines.append(f"{t.name:<84} {value} {t.unit:<1} {sign}{t.limit:>5.3g} {t.unit:<1} {previous:>12}  "
                     f"{t.verdict}  ({t.measured})")
    return "\n".join(lines)

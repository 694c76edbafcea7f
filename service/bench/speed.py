"""Speed and memory targets (``burden bench speed``), measured side by side in one run.

- the trajectory and correction of the whole Sect. 3.4 matrix (11 gears): 0.5 ms or less;
- a full charge with the ratio profile at the online setting: 5 ms or less;
- over HTTP: ``/v1/corrections`` with angles only at no more than 2x the median of ``/healthz``,
  with the ratio profile at no more than 6x;
- the resident size of ``burden serve`` after 10,000 logged dumps within 1.5x of its size after 100.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass

import httpx
import numpy as np
import psutil
from tqdm import tqdm

from burden.model import BurdenChain, Scene, default_furnace
from burden.model.correction import correct_angles

from ..schemas import MATRIX_EXAMPLE
from .harness import Timing, format_seconds, time_calls
from .server import running_server

STOCK_LINE = 3.0
CORRECTION_BODY = {"stock_line_m": STOCK_LINE, "matrix": MATRIX_EXAMPLE}
RATIO_BODY = {**CORRECTION_BODY, "scene": {"outputs": ["angles", "ratio_profile"]}}


@dataclass(frozen=True)
class Target:
    """One target: what was measured, the value reached and the limit it is held to."""

    name: str
    measured: str
    value: float
    limit: float
    unit: str

    @property
    def met(self) -> bool:
        return self.value <= self.limit


def model_targets(rounds: int) -> tuple[list[Target], dict[str, Timing]]:
    """The correction and the charge, timed in-process, interleaved."""
    config = default_furnace()
    angles = BurdenChain(config, Scene.build(outputs=("angles",)))
    charge = BurdenChain(config, Scene.build(outputs=("angles", "ratio_profile")))
    bed = charge.run(STOCK_LINE).bed
    stream = angles.stream([m for m, _ in config.matrix.rows()])
    nominal = np.array([g.chute_angle for _, g in config.matrix.rows()])
    names = ("correction and trajectories, 11 gears (correct_angles)", "the same through BurdenChain.run",
             "charge with ratio on the online bed (120 cells)")
    # The two corrections are compared, so they are interleaved; the charge, ten times longer and
    # with ten times the memory traffic, is timed on its own so that it does not evict their data.
    timings = time_calls({
        names[0]: lambda: correct_angles(config.furnace, stream, nominal, STOCK_LINE, config.reference_stock_line),
        names[1]: lambda: angles.run(STOCK_LINE),
    }, rounds=rounds)
    timings.update(time_calls({names[2]: lambda: charge.run(STOCK_LINE, bed=bed)}, rounds=rounds))
    return [Target("correction of the Sect. 3.4 matrix", names[0], timings[names[0]].median * 1e3, 0.5, "ms"),
            Target("full charge with the ratio profile", names[2], timings[names[2]].median * 1e3, 5.0, "ms")], timings


def http_targets(rounds: int) -> tuple[list[Target], dict[str, Timing]]:
    """``/healthz`` and ``/v1/corrections`` against a real ``burden serve``, interleaved."""
    with tempfile.TemporaryDirectory() as tmp, running_server(tmp) as server, \
            httpx.Client(base_url=server.url, timeout=30.0) as client:
        def get(path):
            return lambda: _ok(client.get(path))

        def post(body):
            return lambda: _ok(client.post("/v1/corrections", json=body))

        timings = time_calls({"GET /healthz": get("/healthz"),
                              "POST /v1/corrections, angles": post(CORRECTION_BODY),
                              "POST /v1/corrections, ratio_profile": post(RATIO_BODY)}, rounds=rounds)
    health, angles, ratio = (t.median for t in timings.values())
    return [Target("/v1/corrections angles only vs /healthz", "median ratio", angles / health, 2.0, "x"),
            Target("/v1/corrections with ratio profile vs /healthz", "median ratio", ratio / health, 6.0, "x")], timings


def memory_target(dumps: int, progress: bool = True) -> tuple[list[Target], dict[str, float]]:
    """Resident size of ``burden serve`` after 100 and after ``dumps`` logged dumps."""
    sizes = {}
    with tempfile.TemporaryDirectory() as tmp, running_server(tmp) as server, \
            httpx.Client(base_url=server.url, timeout=60.0) as client:
        process = psutil.Process(server.process.pid)
        for i in tqdm(range(dumps), desc="dumps", unit="dump", disable=not progress or None):
            _ok(client.post("/v1/dumps", json=_dump(i)))
            if i + 1 in (100, dumps):
                sizes[i + 1] = process.memory_info().rss / 2**20
    ratio = sizes[dumps] / sizes[100]
    return [Target(f"resident size after {dumps:,} dumps vs after 100", f"{sizes[100]:.1f} MiB -> "
                   f"{sizes[dumps]:.1f} MiB", ratio, 1.5, "x")], sizes


def _dump(i: int) -> dict:
    """Coke then ore, the stock line wandering between 1.4 and 2.4 m."""
    material = ("coke", "ore")[i % 2]
    stock_line = 1.4 + 0.5 * (1 + ((i // 2) % 7 - 3) / 3)
    return {"dump_id": f"bench-{i:06d}", "material": material, "stock_line_m": round(stock_line, 3),
            "batch_mass_kg": {"coke": 8800.0, "ore": 36000.0}[material], "matrix": MATRIX_EXAMPLE[material]}


def _ok(response: httpx.Response) -> httpx.Response:
    response.raise_for_status()
    return response


def run(quick: bool, progress: bool = True) -> tuple[list[Target], dict[str, Timing], dict[str, float]]:
    rounds = 7 if quick else 25
    steps: list[Callable[[], tuple[list[Target], dict]]] = [
        lambda: model_targets(rounds), lambda: http_targets(rounds)]
    targets, timings = [], {}
    for step in tqdm(steps, desc="targets", unit="step", disable=not progress or None):
        reached, measured = step()
        targets += reached
        timings.update(measured)
    reached, sizes = memory_target(1_000 if quick else 10_000, progress)
    return targets + reached, timings, sizes


def table(targets: list[Target], timings: dict[str, Timing]) -> str:
    lines = [f"{'measured':<52} {'median':>9} {'IQR':>21} {'runs':>5}"]
    for name, t in timings.items():
        lines.append(f"{name:<52} {format_seconds(t.median):>9} {format_seconds(t.q1) + '-' + format_seconds(t.q3):>21} "
                     f"{t.runs:>5}")
    lines += ["", f"{'target':<52} {'reached':>10} {'limit':>8}  verdict"]
    for t in targets:
        lines.append(f"{t.name:<52} {t.value:>8.3g} {t.unit:<1} {t.limit:>6.3g} {t.unit:<1}  "
                     f"{'met' if t.met else 'MISSED'}  ({t.measured})")
    return "\n".join(lines)

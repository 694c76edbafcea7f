"""What-ifs apart from dumps: a bounded executor, a cost cap per request and the last plots.

A what-if (``/v1/trajectories``, a ``/v1/corrections`` scene too heavy for the event loop, a
dump's plot) runs in :class:`WhatIfs`: at most ``workers`` at once in threads of their own
(an anyio capacity limiter, so they never take the default thread pool's tokens, which dumps
and reads use), at most ``queue`` more waiting; beyond that the request is refused at once with
503 and ``Retry-After``. Before it is queued, a correction's cost is estimated
(:func:`correction_cost`) and one over the cap is refused with 422, naming what makes it costly.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import anyio

from burden.model import BurdenChain
from burden.model.charging import ChargingMatrix
from burden.model.correction import bracketing_grid
from burden.model.scene import Numerics

from .errors import ApiError, WhatIfsBusy
from .metrics import Metrics

T = TypeVar("T")

CORIOLIS_SEARCH_COST = 18.0
"""The correction's root search with the Coriolis ODE, the bracketing grid's launches aside."""
CORIOLIS_GRID_POINT_COST = 0.01
"""The Coriolis ODE of each point of the bracketing grid for each distinct stream, at ``ode_rtol``
1e-8 (the grid's launches, integrated once per grid and then cached)."""
CORIOLIS_RTOL_POWER = 1.0 / 8.0
"""Below 1e-8, ``ode_rtol`` makes the search cost ``f = (1e-8 / ode_rtol) ** CORIOLIS_RTOL_POWER``
times more and each grid point ``f^2`` times more (fitted to 12-1,800 ms measured at 1e-4 to
1e-13 and 1 to 0.01 deg; a looser tolerance is counted as 1e-8)."""
GEAR_COST = 0.05
"""Each gear of the correction without the ODE."""
CHARGE_COST = 5.0
"""A charge's fixed part (descent, grid, ratio, layers), with the default warm-up charges'."""
WARMUP_CHARGE_COST = 0.5
"""The fixed part of each warm-up charge past the default (0.8 ms measured for the paper's matrix
with the original model at 5 m, of which its 30 rings' 0.3)."""
RING_COST = {"stock_line": 0.01, "surface": 0.5}
"""Each ring laid, by landing: on the flat stock line, or on the burden surface (each ring's
streams are followed to their crossing with the surface as it grows)."""
MATCH_CHARGES_PER_GEAR = 10
"""The profile-matching correction (``ratio_profile``) lays about this many steady-state charges
per gear (a warm-up and the charge each): 89 and 138 charge evaluations for the paper's 11 gears
at 3 and 4 m (docs/model.md, "Cost")."""
TABLE_LINE_COST = {False: 0.02, True: 0.06}
"""Each stock line of a correction table, without and with the Coriolis ODE (20 and 60 ms for
1,000 lines, measured)."""
NAMED_SHARE = 0.1
"""The Coriolis search is named among what makes a correction costly from this share of its cost on."""
DEFAULT_WARMUP = Numerics().warmup_charges
"""More warm-up charges than this are named among what makes a what-if costly."""
REMEDIES = {
    "stock_lines_m": "send fewer stock lines",
    "matrix": "send fewer gears or rings",
    "scene.effects.coriolis": "switch off coriolis",
    "scene.effects.landing": "land the rings on the stock line (landing=stock_line)",
    "scene.correction": "choose a correction other than ratio_profile",
    "scene.outputs": "leave out the outputs that charge (profile, ratio_profile, layers)",
    "scene.numerics.warmup_charges": f"lay fewer warm-up charges ({DEFAULT_WARMUP} when omitted)",
}
"""What lowers the cost that each field of :attr:`Cost.fields` brings, for the 422's reason."""


@dataclass(frozen=True)
class Cost:
    """The estimated cost of a what-if, in milliseconds of one core of the project's 2-core
    machine (measured; docs/service.md, "What-ifs apart from dumps"), and what it comes from."""

    units: float
    gears: int
    rings_laid: int
    fields: tuple[str, ...]


def correction_cost(chain: BurdenChain, matrix: ChargingMatrix) -> Cost:
    """The cost of ``chain.run`` on ``matrix``: the correction, and the charge where the outputs need one
    (every ring of the matrix, laid once per warm-up charge and once more)."""
    effects, scene = chain.scene.effects, chain.scene
    gears = [g for rows in matrix.gears.values() for g in rows]
    search = coriolis_search_cost(chain, matrix)
    units = GEAR_COST * len(gears) + search
    fields = ["matrix"]
    rings_per_charge = sum(g.rings for g in gears) * (scene.numerics.warmup_charges + 1)
    extra_warmups = max(0, scene.numerics.warmup_charges - DEFAULT_WARMUP)
    charges = (1 if "charge" in scene.stages else 0) + (
        MATCH_CHARGES_PER_GEAR * len(gears) if chain.correction == "ratio_profile" else 0)
    if effects.landing == "surface" and charges:
        fields.append("scene.effects.landing")
    if chain.correction == "ratio_profile":
        fields.append("scene.correction")
    elif charges:
        fields.append("scene.outputs")
    if charges and extra_warmups:
        fields.append("scene.numerics.warmup_charges")
    units += charges * (CHARGE_COST + WARMUP_CHARGE_COST * extra_warmups
                        + RING_COST[effects.landing] * rings_per_charge)
    if search >= NAMED_SHARE * units:
        fields.insert(1, "scene.effects.coriolis")
    return Cost(units, len(gears), charges * rings_per_charge, tuple(fields))


def table_cost(chain: BurdenChain, matrix: ChargingMatrix, lines: int) -> Cost:
    """The cost of ``chain.correction_table`` on ``matrix`` for ``lines`` stock lines."""
    coriolis = chain.scene.effects.coriolis
    gears = sum(len(rows) for rows in matrix.gears.values())
    units = lines * TABLE_LINE_COST[coriolis] + GEAR_COST * gears + coriolis_search_cost(chain, matrix)
    return Cost(units, gears, 0, ("stock_lines_m", "matrix") + (("scene.effects.coriolis",) if coriolis else ()))


def coriolis_search_cost(chain: BurdenChain, matrix: ChargingMatrix) -> float:
    """The Coriolis ODE's part of a correction's root search (0 without ``coriolis``): mostly the
    launches on the bracketing grid, which grow with its points (``angle_grid_step``), the distinct
    streams (one per material charged) and the tolerance (``ode_rtol``). It is counted whether or
    not this grid's launches are cached already."""
    if not chain.scene.effects.coriolis:
        return 0.0
    numerics = chain.scene.numerics
    points = bracketing_grid(chain.config.furnace, numerics.angle_grid_step).size
    streams = sum(1 for rows in matrix.gears.values() if rows)
    finer = max(1.0, 1e-8 / numerics.ode_rtol) ** CORIOLIS_RTOL_POWER
    return finer * (CORIOLIS_SEARCH_COST + CORIOLIS_GRID_POINT_COST * points * streams * finer)


def check_cost(cost: Cost, limit: float):
    """Refuse a what-if over ``limit`` (``BURDEN_WHATIF_MAX_COST``) with 422 naming what it comes from."""
    if cost.units <= limit:
        return
    laid = f", {cost.rings_laid:,} rings laid (warm-up charges included)" if cost.rings_laid else ""
    units = math.ceil(cost.units)  # rounded up, so that the cost told is over the cap, as it is
    raise ApiError(422, "matrix", f"this what-if would cost about {units:,} units (ms of CPU) for "
                                  f"{cost.gears} gears{laid}, from {', '.join(cost.fields)}; the cap is "
                                  f"{limit:,.10g} (BURDEN_WHATIF_MAX_COST): "
                                  f"{', or '.join(REMEDIES[field] for field in cost.fields)}", "too_costly",
                   fields=list(cost.fields), cost=units, limit=limit)


class WhatIfs:
    """The what-if executor: ``workers`` threads at once, ``queue`` more waiting, the rest refused."""

    def __init__(self, workers: int, queue: int, metrics: Metrics):
        self.workers, self.queue, self.metrics = workers, queue, metrics
        self.admitted = 0  # running and waiting; changed on the event loop only
        self._limiter = anyio.CapacityLimiter(workers)

    async def run(self, func: Callable[..., T], *args) -> T:
        """``func(*args)`` in a what-if thread, or :class:`WhatIfsBusy` when workers and queue are full."""
        if self.admitted >= self.workers + self.queue:
            raise WhatIfsBusy("body", f"{self.workers} what-ifs are running and {self.queue} waiting "
                                      "(BURDEN_WHATIF_WORKERS, BURDEN_WHATIF_QUEUE); retry after the "
                                      "Retry-After seconds")
        self.admitted += 1
        self.metrics.whatifs_admitted.set(self.admitted)
        try:
            return await anyio.to_thread.run_sync(func, *args, limiter=self._limiter)
        finally:
            self.admitted -= 1
            self.metrics.whatifs_admitted.set(self.admitted)


class RecentPlots:
    """The PNGs of the last ``kept`` dumps drawn, by dump id (a dump's plot never changes: the
    log is append-only and the replay deterministic)."""

    def __init__(self, kept: int):
        self.kept = kept
        self._plots: OrderedDict[str, bytes] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, dump_id: str) -> bytes | None:
        with self._lock:
            png = self._plots.get(dump_id)
            if png is not None:
                self._plots.move_to_end(dump_id)
            return png

    def put(self, dump_id: str, png: bytes):
        with self._lock:
            self._plots[dump_id] = png
            self._plots.move_to_end(dump_id)
            while len(self._plots) > self.kept:
                self._plots.popitem(last=False)

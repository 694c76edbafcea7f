"""The profile-matching correction (``ratio_profile``): chute angles that keep the ore/coke profile.

The paper's goal for the correction is a stable burden distribution when the stock line falls
(Sect. 3.4). Eq. 12 and the path line aim each gear's falling point; this module solves the
inverse problem behind them instead: the angles, one per gear, whose charge at the measured stock
line gives the ore-fraction profile closest to the charge of the nominal angles at the reference
stock line, in least squares over the fractional radius ``r/r_w``.

Each evaluation is a steady-state charge (:func:`ore_fraction_profile`): the gears' trajectories
at the trial angles, :func:`burden.model.charging.warm_up` on a fresh bed, one more
:func:`burden.model.charging.charge` and :func:`burden.model.ratio.top_charge_ratio`. The search is
``scipy.optimize.least_squares`` (trust region reflective, bounded) from the path-line angles,
over a parametrisation that keeps each material's gears in their nominal order inside the chute's
range (:func:`ordered_angles`). docs/model.md, "The profile-matching correction", gives its cost.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .charging import BatchPlan, Gear, charge, plan_batch, warm_up
from .effects import Effects
from .furnace import Furnace
from .landing import FlatStockLine
from .materials import Material
from .ratio import top_charge_ratio
from .trajectory import Stream, solve_trajectories

DIFF_STEP = 1e-2
"""Finite-difference step of the Jacobian, relative to the parameters in [0, 1] [-]: a few tenths
of a degree of chute angle, far above the noise of the heaps' volume tolerance (1e-6 relative).
Measured on the paper's matrix at 3 and 4 m: 1e-3 takes 20-80 % more evaluations for the same
profile."""


@dataclass(frozen=True)
class SteadyCharge:
    """Everything a steady-state charge needs but the chute angles and the stock line.

    Attributes
    ----------
    furnace : Furnace
    batches : tuple of (Material, tuple of Gear, float)
        Each batch's material, gears (in charging order) and mass [kg], in charging order.
    streams : tuple of Stream
        Each batch's stream, one entry per gear.
    effects : Effects
    ode_rtol : float [-]
    cells : int
        Radial cells of the bed.
    warmup_charges : int
    memory_depth : float [m]
    volume_tolerance : float [-]
    closing_kind : str
        The layer kind charged last in a charge (see :func:`burden.model.charging.closing_kind`).
    min_coke_thickness : float [m]
    """

    furnace: Furnace
    batches: tuple[tuple[Material, tuple[Gear, ...], float], ...]
    streams: tuple[Stream, ...]
    effects: Effects
    ode_rtol: float
    cells: int
    warmup_charges: int
    memory_depth: float
    volume_tolerance: float
    closing_kind: str
    min_coke_thickness: float

    @property
    def gears(self) -> int:
        return sum(len(gears) for _, gears, _ in self.batches)

    def plans(self, angles, stock_line: float) -> list[BatchPlan]:
        """The batches with their gears at ``angles`` [rad] (one per gear, in charging order),
        aimed at the landing of ``effects`` on the flat stock line ``stock_line`` [m]."""
        plans, first = [], 0
        for (material, gears, mass), stream in zip(self.batches, self.streams):
            own = np.asarray(angles[first:first + len(gears)], dtype=float)
            first += len(gears)
            landed = solve_trajectories(self.furnace, stream, own, FlatStockLine(stock_line), self.effects,
                                        self.ode_rtol)
            plans.append(plan_batch(self.furnace, material, gears, np.where(landed.moving, own, np.nan),
                                    landed.falling_point, landed.status, mass, stock_line, self.effects,
                                    self.ode_rtol))
        return plans


def ore_fraction_profile(steady: SteadyCharge, angles, stock_line: float) -> np.ndarray:
    """The ore fraction ``t_o/(t_o + t_c)`` [-] of the steady-state charge with the gears at
    ``angles`` [rad] at ``stock_line`` [m], on the bed's grid of fractional radius (NaN where no
    burden lies; see :func:`burden.model.ratio.ore_fraction`).

    The charge is laid after ``warmup_charges`` charges of the same plans on a fresh bed, as a
    what-if is (docs/profile.md, "Charge, batches, dumps").
    """
    plans = steady.plans(angles, stock_line)
    bed = warm_up(steady.furnace, plans, stock_line, steady.cells, steady.warmup_charges, steady.memory_depth,
                  steady.volume_tolerance).bed
    bed = charge(steady.furnace, bed, plans, stock_line, steady.memory_depth, steady.volume_tolerance)[0]
    ratio = top_charge_ratio(steady.furnace, bed, steady.closing_kind, steady.min_coke_thickness)
    return np.full(bed.cells + 1, np.nan) if ratio is None else ratio.ore_fraction


def profile_distance(fraction, reference) -> np.ndarray:
    """``fraction - reference`` [-] node by node, 0 where either is undefined (no burden)."""
    difference = np.asarray(fraction, dtype=float) - np.asarray(reference, dtype=float)
    return np.where(np.isfinite(difference), difference, 0.0)


def ordered_angles(u, groups: Sequence[np.ndarray], bounds: Sequence[tuple[float, float]], fixed):
    """The angles [rad] of the parameters ``u`` in [0, 1], one per free gear.

    Each group (the free gears of one material, by rising nominal angle) is a stick broken from
    its bounds ``(low, high)`` [rad]: ``a_1 = low + u_1 (high - low)`` and
    ``a_k = a_(k-1) + u_k (high - a_(k-1))``, so that any ``u`` in the unit box gives angles in
    the bounds and in their nominal order. ``fixed`` holds the angles of the other gears (NaN
    where free).
    """
    angles = np.array(fixed, dtype=float)
    first = 0
    for gears, (low, high) in zip(groups, bounds):
        previous = low
        for gear, share in zip(gears, u[first:first + len(gears)]):
            previous = previous + share * (high - previous)
            angles[gear] = previous
        first += len(gears)
    return angles


def ordered_parameters(angles, groups: Sequence[np.ndarray], bounds: Sequence[tuple[float, float]]) -> np.ndarray:
    """The inverse of :func:`ordered_angles`: the ``u`` in [0, 1] of ``angles`` [rad], each
    group's angles first sorted into their nominal order and held in their bounds."""
    u = []
    for gears, (low, high) in zip(groups, bounds):
        previous = low
        for angle in np.clip(np.maximum.accumulate(np.asarray(angles, dtype=float)[gears]), low, high):
            room = high - previous
            u.append((angle - previous) / room if room > 0 else 0.0)
            previous = angle
    return np.clip(np.array(u, dtype=float), 0.0, 1.0)


@dataclass(frozen=True)
class Match:
    """The outcome of :func:`match_ratio_profile`.

    Attributes
    ----------
    angles : ndarray [rad]
        One per gear, in charging order.
    start_rms, rms : float [-]
        RMS of :func:`profile_distance` from the reference at the start and at the answer.
    iterations : int
        Jacobian evaluations of the trust-region search.
    evaluations : int
        Steady-state charges evaluated (:func:`ore_fraction_profile`), the Jacobian's included.
    converged : bool
        The search stopped on its tolerance, not on ``max_evaluations``.
    """

    angles: np.ndarray
    start_rms: float
    rms: float
    iterations: int
    evaluations: int
    converged: bool


def match_ratio_profile(steady: SteadyCharge, reference_fraction, start, free, bounds, nominal, stock_line: float,
                        tolerance: float = 3e-3, max_evaluations: int = 400) -> Match:
    """The angles whose ore-fraction profile at ``stock_line`` best matches ``reference_fraction``.

    Parameters
    ----------
    steady : SteadyCharge
    reference_fraction : ndarray [-]
        The ore fraction of the reference charge on the same grid (:func:`ore_fraction_profile`
        of the nominal angles at the reference stock line).
    start : ndarray [rad]
        One angle per gear, in charging order: the search's start (the path-line angles).
    free : ndarray of bool
        The gears the search moves; the others keep their ``start`` angle.
    bounds : sequence of (float, float) [rad]
        The range of each batch's free gears (the chute's tilt range, kept to the rising branch).
    nominal : ndarray [rad]
        The nominal angles, whose order each batch's free gears keep.
    stock_line : float [m]
    tolerance : float [-]
        ``ftol`` and ``xtol`` of :func:`scipy.optimize.least_squares`.
    max_evaluations : int
        Cap on the search's own evaluations (the Jacobian's not counted).

    Notes
    -----
    The objective is ``sum (f(rho_i) - f_ref(rho_i))^2`` over the bed's grid nodes, which are
    evenly spaced in ``rho``: the RMS of :func:`profile_distance` squared times the node count.
    The Jacobian is taken by forward differences (one evaluation per free gear) with a step of
    :data:`DIFF_STEP`. The answer is never worse than the start: the search only accepts steps
    that lower the objective.
    """
    from scipy.optimize import least_squares

    start = np.asarray(start, dtype=float)
    groups, first = [], 0
    for _, gears, _ in steady.batches:
        own = np.arange(first, first + len(gears))
        first += len(gears)
        own = own[free[own]]
        groups.append(own[np.argsort(nominal[own], kind="stable")])
    fixed = np.where(free, np.nan, start)
    distances = []

    def distance(u):
        fraction = ore_fraction_profile(steady, ordered_angles(u, groups, bounds, fixed), stock_line)
        distances.append(profile_distance(fraction, reference_fraction))
        return distances[-1]

    u0 = ordered_parameters(start, groups, bounds)
    if u0.size == 0:
        rms = _rms(distance(u0))
        return Match(ordered_angles(u0, groups, bounds, fixed), rms, rms, 0, len(distances), True)
    found = least_squares(distance, u0, bounds=(0.0, 1.0), method="trf", diff_step=DIFF_STEP, ftol=tolerance,
                          xtol=tolerance, max_nfev=max_evaluations)
    return Match(ordered_angles(found.x, groups, bounds, fixed), _rms(distances[0]), _rms(found.fun),
                 int(found.njev or 0), len(distances), found.status > 0)


def _rms(distance) -> float:
    return float(np.sqrt(np.mean(np.square(distance))))

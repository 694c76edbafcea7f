"""Chute-angle correction for a fluctuating stock line (paper Sect. 3.4, Eq. 12, Fig. 11; SPEC 5).

For each gear: ``L`` is the falling point at the reference stock line with the nominal angle, the
target is ``L' = L + H_d/tan(beta_s)`` with ``H_d = h - h_ref`` (Eq. 12), and the corrected angle
is the one whose falling point at the measured stock line ``h`` is ``L'``.

The falling point is not monotonic in the angle: it peaks (near 57-58 deg by default) and falls
after that, so the paper's single solution in 0-90 deg does not exist in general. The search keeps
to the rising branch: a grid of angles brackets it, and a bracketing solver refines the root.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .effects import Effects
from .errors import InvalidInput, choose
from .furnace import Furnace
from .landing import FlatStockLine
from .trajectory import (
    NO_CHUTE_CONTACT,
    OK,
    STATUS_NAMES,
    Stream,
    Trajectories,
    free_falling_point,
    solve_trajectories,
)

GEAR_STATUS_NAMES = STATUS_NAMES + ("unreachable", "nominal_past_peak")
"""Gear statuses: the trajectory statuses, plus

- ``unreachable``: no angle on the rising branch lands on the target; the corrected angle is the
  nearest feasible one (the lowest angle that meets the chute, or the falling point's peak);
- ``nominal_past_peak``: the nominal angle lies past the peak at the reference stock line; the
  corrected angle is the rising-branch angle with the same falling point.
"""
UNREACHABLE, NOMINAL_PAST_PEAK = len(STATUS_NAMES), len(STATUS_NAMES) + 1


@dataclass(frozen=True)
class RootSearch:
    """Settings of the rising-branch root search.

    Parameters
    ----------
    method : {"illinois", "bisection"}
        ``bisection`` is the paper's dichotomy (Fig. 11); ``illinois`` is regula falsi with the
        Illinois modification, which needs far fewer falling-point evaluations.
    tolerance : float [rad]
        Stop when the error estimate is below this: for ``illinois`` the secant estimate of the
        distance to the root (``|L - L'|`` over the bracket's slope), for ``bisection`` the
        bracket's width.
    max_iterations : int
        The paper's ND.
    grid_step : float [rad]
        Spacing of the angle grid that brackets the rising branch.
    """

    method: str = "illinois"
    tolerance: float = np.radians(1e-4)
    max_iterations: int = 60
    grid_step: float = np.radians(1.0)

    def __post_init__(self):
        choose(ROOT_METHODS, self.method, "numerics.root_method")
        if not (np.isfinite(self.tolerance) and self.tolerance > 0):
            raise InvalidInput("numerics.angle_tolerance", "must be positive")
        if not (isinstance(self.max_iterations, int) and 1 <= self.max_iterations <= 1000):
            raise InvalidInput("numerics.max_iterations", "must be an integer in [1, 1000]")
        if not (np.isfinite(self.grid_step) and np.radians(0.01) <= self.grid_step <= np.radians(10)):
            raise InvalidInput("numerics.angle_grid_step", "must lie in [0.01, 10] deg")


@dataclass(frozen=True)
class Corrections:
    """Corrected chute angles, one entry per gear.

    Attributes
    ----------
    nominal_angle : ndarray [rad]
    corrected_angle : ndarray [rad]
        NaN where the stream cannot reach the burden at all (see ``status_code``).
    reference_falling_point : ndarray [m]
        ``L`` at the reference stock line and the nominal angle.
    target_falling_point : ndarray [m]
        ``L'`` of Eq. 12.
    status_code : ndarray of int
        Index into :data:`GEAR_STATUS_NAMES`.
    residual : ndarray [m]
        ``|L(alpha') - L'|`` reached by the search (0 where it did not run).
    reference_status_code : ndarray of int
        The trajectory status (:data:`burden.model.trajectory.STATUS_NAMES`) at the nominal angles and
        the reference stock line.
    corrected : Trajectories
        At the corrected angles (the nominal one where there is none) and the measured stock line.
    iterations : int
        Solver iterations used (the largest over the gears).
    converged : bool
        Every gear's search met the tolerance within ``max_iterations``.
    search : RootSearch
    """

    nominal_angle: np.ndarray
    corrected_angle: np.ndarray
    reference_falling_point: np.ndarray
    target_falling_point: np.ndarray
    status_code: np.ndarray
    residual: np.ndarray
    reference_status_code: np.ndarray
    corrected: Trajectories
    iterations: int
    converged: bool
    search: RootSearch

    @property
    def status(self) -> list[str]:
        return [GEAR_STATUS_NAMES[c] for c in self.status_code]


def target_falling_point(reference_falling_point, stock_line, reference_stock_line, stack_angle):
    """``L' = L + H_d/tan(beta_s)`` with ``H_d = h - h_ref`` (Eq. 12) [m].

    Parameters
    ----------
    reference_falling_point : float or ndarray [m]
    stock_line, reference_stock_line : float [m]
    stack_angle : float [rad]

    Examples
    --------
    >>> round(float(target_falling_point(2.0, 3.0, 1.4, np.radians(83))), 4)
    2.1965
    """
    return reference_falling_point + (stock_line - reference_stock_line) / np.tan(stack_angle)


def correct_angles(furnace: Furnace, stream: Stream, nominal_angle, stock_line: float,
                   reference_stock_line: float, effects: Effects = Effects(),
                   search: RootSearch | None = None, ode_rtol: float = 1e-8) -> Corrections:
    """Correct each gear's chute angle for a measured stock line (Sect. 3.4).

    Parameters
    ----------
    furnace : Furnace
    stream : Stream
        One entry per gear.
    nominal_angle : ndarray [rad]
        The gears' angles in the charging matrix, set for the reference stock line.
    stock_line : float [m]
        The measured stock line ``h``.
    reference_stock_line : float [m]
        The specified stock line ``h_ref`` (1.4 m in the paper).
    effects : Effects
        The falling points are taken on a flat stock line whatever ``effects.landing`` says:
        Eq. 12 is defined on flat stock lines.
    search : RootSearch, optional
        The defaults of :class:`RootSearch` when omitted.
    ode_rtol : float [-]

    Notes
    -----
    A stock line above the reference gives ``H_d < 0``; the same formula applies.
    """
    for name, value in (("stock_line", stock_line), ("reference_stock_line", reference_stock_line)):
        check_stock_line(furnace, value, name)
    search = search or RootSearch()
    nominal = np.atleast_1d(np.asarray(nominal_angle, dtype=float))
    stream = stream.broadcast(nominal.size)

    reference, past_peak, grid, on_grid, which = _reference_and_grid(furnace, stream, nominal, stock_line,
                                                                     reference_stock_line, effects, search, ode_rtol)
    target = target_falling_point(reference, stock_line, reference_stock_line, furnace.stack_angle)
    branch = _rising_branch(grid, on_grid).take(which)
    unreachable = branch.unreachable(target)
    branch = _refine_peaks(branch, target > branch.peak_value, lambda rows, angles: free_falling_point(
        furnace, stream.take(rows).expanded(), angles, stock_line, effects, ode_rtol))
    angle, residual, iterations, converged = _solve(branch, target, ~unreachable, search, lambda a: free_falling_point(
        furnace, stream, a, stock_line, effects, ode_rtol, checked=False))

    has_reference = np.isfinite(reference)
    flat = Effects(**{**vars(effects), "landing": "stock_line"})
    reference_status = _reference_status(furnace, stream, nominal, reference, reference_stock_line, flat, ode_rtol)
    angle = np.where(has_reference & np.isfinite(angle), angle, nominal)
    new_traj = solve_trajectories(furnace, stream, angle, FlatStockLine(stock_line), flat, ode_rtol)
    reachable = (new_traj.status_code == OK) & (reference_status == OK)
    status = np.where(reference_status != OK, reference_status,
                      np.where(new_traj.status_code != OK, new_traj.status_code,
                               np.where(unreachable, UNREACHABLE,
                                        np.where(past_peak, NOMINAL_PAST_PEAK, OK))))
    return Corrections(
        nominal_angle=nominal,
        corrected_angle=np.where(reachable, angle, np.nan),
        reference_falling_point=reference,
        target_falling_point=np.where(has_reference, target, np.nan),
        status_code=status,
        residual=np.where(reachable, residual, np.nan),
        reference_status_code=reference_status,
        corrected=new_traj,
        iterations=iterations,
        converged=converged,
        search=search,
    )


def _reference_status(furnace, stream, nominal, reference, reference_stock_line, effects, ode_rtol):
    """The trajectory status at each nominal angle and the reference stock line. A finite
    falling point means the stream got there; only the others need a full solve for the reason."""
    status = np.where(nominal <= furnace.chute.contact_angle, NO_CHUTE_CONTACT, OK)
    missing = np.isnan(reference)
    if missing.any():
        status[missing] = solve_trajectories(furnace, stream.take(missing), nominal[missing],
                                             FlatStockLine(reference_stock_line), effects, ode_rtol).status_code
    return status


def _reference_and_grid(furnace, stream, nominal, stock_line, reference_stock_line, effects, search, ode_rtol):
    """In one evaluation: the falling points at the nominal angles and a step past them at the
    reference stock line (past the peak when the step lowers it), and on the bracketing grid of
    angles at the measured stock line, once per distinct stream (row ``which[i]`` for gear ``i``)."""
    n = nominal.size
    grid = np.arange(furnace.chute.contact_angle + 1e-6, np.pi / 2, search.grid_step)
    distinct, which = stream.distinct()
    angles = np.concatenate([nominal, np.minimum(nominal + np.radians(0.01), np.pi / 2),
                             np.tile(grid, len(distinct.friction))])
    depths = np.concatenate([np.full(2 * n, reference_stock_line), np.full(angles.size - 2 * n, stock_line)])
    values = free_falling_point(furnace, Stream.join([stream, stream, distinct.repeat(grid.size)]), angles, depths,
                                effects, ode_rtol)
    reference = values[:n]
    return reference, values[n:2 * n] < reference, grid, values[2 * n:].reshape(-1, grid.size), which


def check_stock_line(furnace: Furnace, depth: float, name: str = "stock_line"):
    """Refuse a stock line outside (suspension point, bottom of the stack] [m]."""
    top, bottom = furnace.chute.suspension_depth, furnace.bottom_depth
    if not (np.isfinite(depth) and top < depth <= bottom):
        raise InvalidInput(name, f"must lie in ({top:g}, {bottom:g}] m: between the chute's "
                                 "suspension point and the bottom of the stack")


@dataclass(frozen=True)
class _Branch:
    """The rising branch of ``L(alpha)`` per row: from grid index ``start`` to ``end``, where
    ``peak`` (refined between grid points when needed) tops it."""

    grid: np.ndarray
    values: np.ndarray
    start: np.ndarray
    end: np.ndarray
    start_value: np.ndarray
    peak: np.ndarray
    peak_value: np.ndarray

    def take(self, rows) -> _Branch:
        return _Branch(self.grid, self.values[rows], self.start[rows], self.end[rows], self.start_value[rows],
                       self.peak[rows], self.peak_value[rows])

    def unreachable(self, target):
        return ~((target >= self.start_value) & (target <= self.peak_value))


def _rising_branch(grid, values) -> _Branch:
    """First run of finite, strictly rising values on each row; its peak is the run's last point."""
    n = grid.size
    finite = np.isfinite(values)
    start = np.argmax(finite, axis=1)
    with np.errstate(invalid="ignore"):
        rises = np.diff(values, axis=1) > 0
    index = np.arange(n - 1)[None, :]
    stops = ~rises & (index >= start[:, None])
    end = np.where(stops.any(axis=1), np.argmax(stops, axis=1), n - 1)
    rows = np.arange(values.shape[0])
    return _Branch(grid, values, start, end, values[rows, start], grid[end], values[rows, end])


def _refine_peaks(branch: _Branch, wanted, falling_point) -> _Branch:
    """Locate the peak of the rows in ``wanted`` between grid points: two parabolic steps, the
    second on a stencil ten times finer, each kept only if it raises the falling point."""
    interior = wanted & (branch.end > branch.start) & (branch.end < branch.grid.size - 1)
    if not interior.any():
        return branch
    rows = np.flatnonzero(interior)
    centre, width = branch.peak[rows], np.full(rows.size, branch.grid[1] - branch.grid[0])
    y1 = branch.peak_value[rows]
    y0, y2 = branch.values[rows, branch.end[rows] - 1], branch.values[rows, branch.end[rows] + 1]
    peak, value = branch.peak.copy(), branch.peak_value.copy()
    for _ in range(2):
        with np.errstate(invalid="ignore", divide="ignore"):
            shift = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
        candidate = centre + np.where(np.isfinite(shift), np.clip(shift, -1.0, 1.0), 0.0) * width
        width = width / 10.0
        stencil = falling_point(rows, np.stack([candidate - width, candidate, candidate + width], axis=1))
        better = stencil[:, 1] > value[rows]
        peak[rows] = np.where(better, candidate, peak[rows])
        value[rows] = np.where(better, stencil[:, 1], value[rows])
        centre, (y0, y1, y2) = candidate, stencil.T
    return _Branch(branch.grid, branch.values, branch.start, branch.end, branch.start_value, peak, value)


def _solve(branch: _Branch, target, reachable, search: RootSearch, falling_point):
    """Bracket each reachable target on the grid, then refine it with the chosen method.

    Returns the angles [rad], the residuals ``|L - L'|`` [m], the iterations used and whether
    every search converged. Unreachable targets get the nearest feasible angle.
    """
    values, grid = branch.values, branch.grid
    rows = np.arange(values.shape[0])
    index = np.arange(grid.size)[None, :]
    in_branch = (index >= branch.start[:, None]) & (index <= branch.end[:, None])
    with np.errstate(invalid="ignore"):
        above = in_branch & (values >= target[:, None])
    on_grid = above.any(axis=1)
    hi_index = np.where(on_grid, np.argmax(above, axis=1), branch.end)
    lo_index = np.maximum(hi_index - 1, branch.start)
    lo = np.where(on_grid, grid[lo_index], grid[branch.end])
    hi = np.where(on_grid, grid[hi_index], branch.peak)
    f_lo = np.where(on_grid, values[rows, lo_index], values[rows, branch.end]) - target
    f_hi = np.where(on_grid, values[rows, hi_index], branch.peak_value) - target

    step, error_estimate = choose(ROOT_METHODS, search.method, "numerics.root_method")
    angle, f_angle = hi, f_hi
    active = reachable & (f_lo < 0) & (f_hi > 0)
    last_side = np.zeros(rows.size)
    iterations = 0
    while active.any() and iterations < search.max_iterations:
        iterations += 1
        trial = np.where(active, step(lo, hi, f_lo, f_hi), angle)
        f_trial = falling_point(trial) - target
        left = active & (f_trial < 0)
        right = active & (f_trial >= 0)
        # Illinois: when the same end is replaced twice running, halve the value at the other.
        f_hi = np.where(left & (last_side < 0), 0.5 * f_hi, f_hi)
        f_lo = np.where(right & (last_side > 0), 0.5 * f_lo, f_lo)
        lo, f_lo = np.where(left, trial, lo), np.where(left, f_trial, f_lo)
        hi, f_hi = np.where(right, trial, hi), np.where(right, f_trial, f_hi)
        last_side = np.where(left, -1.0, np.where(right, 1.0, last_side))
        angle, f_angle = np.where(active, trial, angle), np.where(active, f_trial, f_angle)
        error = error_estimate(lo, hi, f_lo, f_hi, f_trial)
        active = active & ~(error < search.tolerance) & (f_trial != 0) & (hi - lo >= search.tolerance)

    nearest = np.where(target < branch.start_value, grid[branch.start], branch.peak)
    angle = np.where(reachable, angle, nearest)
    residual = np.where(reachable, np.abs(f_angle), 0.0)
    return angle, residual, iterations, not active.any()


def _illinois(lo, hi, f_lo, f_hi):
    with np.errstate(invalid="ignore", divide="ignore"):
        trial = hi - f_hi * (hi - lo) / (f_hi - f_lo)
    return np.where(np.isfinite(trial) & (trial > lo) & (trial < hi), trial, 0.5 * (lo + hi))


def _secant_distance(lo, hi, f_lo, f_hi, f_trial):
    """Distance to the root [rad] estimated from the last residual and the bracket's slope."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.abs(f_trial) * (hi - lo) / np.abs(f_hi - f_lo)


def _bisection(lo, hi, f_lo, f_hi):
    return 0.5 * (lo + hi)


def _bracket_width(lo, hi, f_lo, f_hi, f_trial):
    return hi - lo


ROOT_METHODS = {"illinois": (_illinois, _secant_distance), "bisection": (_bisection, _bracket_width)}
"""Bracketing methods: a step rule mapping a bracket ``[lo, hi]`` and its end values to a trial
angle, and the error estimate [rad] that is compared with the tolerance."""

"""Chute-angle correction for a fluctuating stock line (paper Sect. 3.4, Eq. 12, Fig. 11).

For each gear: ``L`` is the falling point at the reference stock line with the nominal angle, the
target ``L'`` is where that falling point should be at the measured stock line ``h``
(:data:`TARGETS`: Eq. 12, or the uniform-descent path line), and the corrected angle is the one
whose falling point at ``h`` is ``L'``. A gear below the contact angle falls down the axis at every
stock line and keeps its angle; a corrected angle outside the chute's tilt range is held at the
limit. The profile-matching correction is built on these in :mod:`burden.model.matching`.

The falling point is not monotonic in the angle: it peaks (near 57-58 deg by default) and falls
after that, so the paper's single solution in 0-90 deg does not exist in general. The search keeps
to the rising branch: a grid of angles brackets it, and a bracketing solver refines the root.

The steps are kept apart so that each can change alone: the reference falling points (cached per
matrix and furnace), the targets (an array the search takes as given), the bracketing grid (the
chute-tip launches on it are cached; the flights to the stock line are not), and the root search.
The search runs on Python floats for one stock line in the common case (:func:`correct_angles`)
and vectorised over many stock lines otherwise (:func:`correct_angles_table`); both call the same
equations (:mod:`burden.model.trajectory`) and the same step rules (:data:`ROOT_METHODS`).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache, partial
from typing import NamedTuple

import numpy as np

from .brackets import bisection_step, illinois_step, narrow_brackets
from .effects import Effects
from .errors import BurdenError, InvalidInput, choose, is_integer, is_number, shown
from .furnace import Furnace, effective_length
from .landing import SCALAR_MATH, BurdenSurface, FlatStockLine
from .materials import outside_fit
from .trajectory import (
    AXIS_FALL,
    OK,
    STATUS_NAMES,
    Stream,
    Trajectories,
    chute_slide,
    flat_flight,
    flat_landing,
    flat_trajectories,
    free_falling_point,
    lands_clear,
    solve_trajectories,
    status_on_stock_line,
    tip_launch,
)

GEAR_STATUS_NAMES = STATUS_NAMES + ("unreachable", "nominal_past_peak", "at_tilt_limit")
"""Gear statuses: the trajectory statuses (``axis_fall``: the gear lies below the contact angle,
keeps its nominal angle and charges the centre), plus

- ``unreachable``: no angle on the rising branch lands on the target; the corrected angle is the
  nearest feasible one (the lowest angle that meets the chute, or the falling point's peak);
- ``nominal_past_peak``: the nominal angle lies past the peak at the reference stock line; the
  corrected angle is the rising-branch angle with the same falling point;
- ``at_tilt_limit``: the corrected angle would leave the chute's tilt range; it is held at the
  limit, and the falling point is the one reached there.
"""
UNREACHABLE, NOMINAL_PAST_PEAK, AT_TILT_LIMIT = range(len(STATUS_NAMES), len(STATUS_NAMES) + 3)
OFF_TARGET = (UNREACHABLE, AT_TILT_LIMIT)
"""Statuses whose gear is not at its target by design: their residual is how far the nearest feasible
angle or the tilt limit leaves it, not how far the root search came, and the search's largest
residual (``max_falling_point_residual_m``) leaves them out."""

CORRECTIONS = {
    "eq12": "the paper's Eq. 12: the reference falling point moved by the wall's own displacement",
    "path_line": "the reference falling point carried along the uniform-descent path line, L r_w(h)/r_w(h_ref)",
    "ratio_profile": "the angles whose ore/coke profile at the measured stock line best matches the reference "
                     "profile (burden.model.matching)",
}
"""The chute-angle corrections a scene or a furnace file may name; the first two are closed-form
targets (:data:`TARGETS`), the third an optimisation over charges."""


GRID_STEP_RANGE = (np.radians(0.01), np.radians(10.0))
"""The bracketing grid's step [rad]: 0.01 to 10 deg."""


def _grid_step_reason(step) -> str:
    """Why ``step`` is no grid step [rad], and, where it reads as one in degrees, that it is in radians."""
    low, high = GRID_STEP_RANGE
    low_deg, high_deg = np.degrees(GRID_STEP_RANGE)
    reason = f"must lie in [{low:.3g}, {high:.3g}] rad ({low_deg:g} to {high_deg:g} deg), got {shown(step)}"
    if is_number(step) and low_deg <= step <= high_deg:
        reason += f": the step is in radians ({step:g} deg is {np.radians(step):.4g} rad)"
    return reason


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
        if not (is_number(self.tolerance) and self.tolerance > 0):
            raise InvalidInput("numerics.angle_tolerance", "must be a positive number [rad], "
                               f"got {shown(self.tolerance)}")
        if not (is_integer(self.max_iterations) and 1 <= self.max_iterations <= 1000):
            raise InvalidInput("numerics.max_iterations", "must be an integer in [1, 1000], "
                               f"got {shown(self.max_iterations)}")
        if not (is_number(self.grid_step) and GRID_STEP_RANGE[0] <= self.grid_step <= GRID_STEP_RANGE[1]):
            raise InvalidInput("numerics.angle_grid_step", _grid_step_reason(self.grid_step))


@dataclass(frozen=True)
class Corrections:
    """Corrected chute angles, one entry per gear.

    Attributes
    ----------
    nominal_angle : ndarray [rad]
    corrected_angle : ndarray [rad]
        NaN where the stream cannot reach the burden at all (see ``status_code``).
    reference_falling_point : ndarray [m]
        ``L`` at the reference stock line and the nominal angle (read-only: shared with the cache).
    target_falling_point : ndarray [m]
        ``L'`` of the target (:data:`TARGETS`); 0 for a gear that falls down the axis.
    status_code : ndarray of int
        Index into :data:`GEAR_STATUS_NAMES`.
    residual : ndarray [m]
        ``|L(alpha') - L'|`` reached (0 where no search ran: the nominal angle at the reference
        stock line, a gear on the axis).
    reference_status_code : ndarray of int
        The trajectory status (:data:`burden.model.trajectory.STATUS_NAMES`) at the nominal angles and
        the reference stock line (read-only: shared with the cache).
    falling_point, wall_collision, collision_depth, attenuation_extrapolated : ndarray
        Those of ``corrected``: where each corrected stream lands [m] (the wall radius after a
        collision), whether it hits the wall and at what depth [m] (NaN without one), and whether
        its ``k`` is extrapolated.
    make_corrected : callable
        Makes ``corrected`` when it is first read: a chain's gears need only the four fields
        above, and the search on floats leaves the trajectories' arrays still to be assembled.
        The search on floats also leaves the per-gear fields as Python lists: each array is made
        when first read (:meth:`of_columns`), and :meth:`values` reads the lists.
    iterations : int
        Solver iterations used (the largest over the gears).
    converged : bool
        Every gear's search met the tolerance within ``max_iterations``.
    search : RootSearch
    corrected : Trajectories
        At the corrected angles (the nominal one where there is none), landing on the measured
        stock line or on the surface the correction was given.
    """

    nominal_angle: np.ndarray
    corrected_angle: np.ndarray
    reference_falling_point: np.ndarray
    target_falling_point: np.ndarray
    status_code: np.ndarray
    residual: np.ndarray
    reference_status_code: np.ndarray
    falling_point: np.ndarray
    wall_collision: np.ndarray
    collision_depth: np.ndarray
    attenuation_extrapolated: np.ndarray
    make_corrected: Callable[[], Trajectories] = field(repr=False, compare=False)
    iterations: int
    converged: bool
    search: RootSearch

    @cached_property
    def corrected(self) -> Trajectories:
        return self.make_corrected()

    @property
    def status(self) -> list[str]:
        return [GEAR_STATUS_NAMES[c] for c in self.values("status_code")]

    @classmethod
    def of_columns(cls, columns: dict[str, tuple[type, Sequence]], **fields) -> Corrections:
        """Corrections whose per-gear fields named in ``columns`` are given as ``(dtype, values)``,
        Python values one per gear, and made into arrays only when first read: a chain that asks
        for angles reads them with :meth:`values`, and numpy's cost per call on a few gears would
        be most of the bookkeeping (docs/speed.md, "Fifth round"). ``fields`` are the others."""
        corrections = object.__new__(cls)
        corrections.__dict__.update(fields, _columns=columns)  # frozen: not through __setattr__
        return corrections

    def __getattr__(self, name: str):
        # Reached only for an attribute not set: a field given to of_columns, made on first read.
        columns = self.__dict__.get("_columns")
        if columns is None or name not in columns:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        dtype, values = columns[name]
        array = np.array(values, dtype=dtype)
        object.__setattr__(self, name, array)
        return array

    def values(self, name: str) -> Sequence:
        """The per-gear field ``name`` as Python values, one per gear (``tolist`` of the array);
        not to be changed: they may be those the array is made from."""
        columns = self.__dict__.get("_columns")
        if columns is not None and name in columns:
            return columns[name][1]
        return getattr(self, name).tolist()


def eq12_target(reference_falling_point, stock_line, reference_stock_line, furnace: Furnace):
    """``L' = L + (r_w(h) - r_w(h_ref))`` [m]: Eq. 12, the paper's target.

    The reference falling point follows the wall: it moves by the wall's own displacement
    between the two stock lines. Below the throat that is ``H_d/tan(beta_s)`` with ``H_d`` the
    depth below ``max(h_ref, H_h)`` (the paper's ``L + H_d/tan(beta_s)``); inside the throat, on
    either side of the reference, it is zero.

    Parameters
    ----------
    reference_falling_point : float or ndarray [m]
        ``L``, the nominal angle's falling point at the reference stock line.
    stock_line : float or ndarray [m]
        The measured stock line ``h``; broadcasts with ``reference_falling_point``.
    reference_stock_line : float [m]
    furnace : Furnace

    Examples
    --------
    >>> round(float(eq12_target(2.0, 3.0, 1.4, Furnace())), 4)  # 2 + (3.0 - 1.7)/tan(83 deg)
    2.1596
    """
    return reference_falling_point + (furnace.wall_radius(stock_line) - furnace.wall_radius(reference_stock_line))


def path_line_target(reference_falling_point, stock_line, reference_stock_line, furnace: Furnace):
    """``L' = L r_w(h)/r_w(h_ref)`` [m]: where uniform descent carries the reference falling point.

    Uniform descent (Sect. 2.1.3) keeps every point's fractional radius ``r/r_w(z)``, so a point
    at ``L`` moves out by only ``L/r_w`` of the wall's displacement: this is the path line of
    the reference falling point, which Eq. 12 replaces by the wall's slope.

    Parameters
    ----------
    reference_falling_point : float or ndarray [m]
    stock_line : float or ndarray [m]
    reference_stock_line : float [m]
    furnace : Furnace

    Examples
    --------
    >>> round(float(path_line_target(2.0, 3.0, 1.4, Furnace())), 4)  # 2 (3 + 1.3/tan(83 deg))/3
    2.1064
    """
    return reference_falling_point * (furnace.wall_radius(stock_line) / furnace.wall_radius(reference_stock_line))


TARGETS = {"eq12": eq12_target, "path_line": path_line_target}
"""The closed-form targets of :data:`CORRECTIONS`: ``target(L, h, h_ref, furnace) -> L'`` [m],
vectorised. Each gives back ``L`` exactly at ``h == h_ref``."""


def target_falling_point(reference_falling_point, stock_line, reference_stock_line, furnace: Furnace,
                         target: str = "eq12"):
    """``L'`` [m] of the closed-form ``target`` (:data:`TARGETS`) for the reference falling points ``L`` [m]."""
    return choose(TARGETS, target, "scene.correction")(reference_falling_point, stock_line, reference_stock_line,
                                                       furnace)


CACHE_SIZE = 256
"""Entries kept by each of the correction's caches (setups, reference falling points, grid launches)."""


FULL_TILT = (0.0, math.pi / 2)
"""A tilt range [rad] that holds every angle the trajectory model takes."""


def correct_angles(furnace: Furnace, stream: Stream, nominal_angle, stock_line: float,
                   reference_stock_line: float, effects: Effects = Effects(),
                   search: RootSearch | None = None, ode_rtol: float = 1e-8, target: str = "eq12",
                   tilt_range: tuple[float, float] = FULL_TILT, surface: BurdenSurface | None = None) -> Corrections:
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
        ``effects.landing`` is not read: where the falling points are taken is ``surface``'s to say.
    search : RootSearch, optional
        The defaults of :class:`RootSearch` when omitted.
    ode_rtol : float [-]
    target : {"eq12", "path_line"}
        The closed-form target of :data:`TARGETS`.
    tilt_range : (float, float) [rad]
        The chute's tilt range: a corrected angle outside is held at the limit (``at_tilt_limit``).
    surface : BurdenSurface, optional
        Aim at falling points on this burden surface (the bed descended to ``h``) rather than on
        the flat stock line ``h``. The targets still come from the flat reference falling points:
        Eq. 12 is defined on flat stock lines.

    Notes
    -----
    A stock line above the reference moves the target inward (or not at all inside the throat).
    At ``h == h_ref`` every gear on its rising branch keeps its nominal angle exactly, without a
    search; a gear below the contact angle (``axis_fall``) keeps it at every stock line. When every
    gear's target lies on its rising branch of a flat stock line (and without ``coriolis``), the
    search runs on Python floats, scanning the grid only until every target is bracketed;
    otherwise it is the search of :func:`correct_angles_table` for this one stock line. Both give
    the same answers.
    """
    for name, value in (("stock_line", stock_line), ("reference_stock_line", reference_stock_line)):
        if not isinstance(value, (int, float)) and np.ndim(value) != 0:
            raise InvalidInput(name, "must be one stock line [m] (correct_angles_table takes many)")
        check_stock_line(furnace, value, name)
    search, nominal, stream, setup = _prepared(furnace, stream, nominal_angle, reference_stock_line, effects, search,
                                               ode_rtol)
    reference = setup.reference
    at_reference = stock_line == reference_stock_line
    goal = target_falling_point(reference.falling_point, stock_line, reference_stock_line, furnace, target)
    lean = None if surface is not None else _lean_roots(furnace, setup, goal.tolist(), at_reference, stock_line,
                                                        effects, search, ode_rtol)
    if lean is None:
        known = reference.kept_at_reference if at_reference else reference.kept
        roots = (_surface_roots if surface is not None else _flat_roots)(
            furnace, stream, setup, goal[None, :], known[None, :], surface or np.array([float(stock_line)]), effects,
            search, ode_rtol)
    else:
        lean_corrections = _lean_corrections(furnace, stream, nominal, setup, goal, lean, stock_line, tilt_range,
                                             search)
        if lean_corrections is not None:
            return lean_corrections
        roots = lean.roots()
    angle, at_limit = _held_in_tilt_range(_angle_or_nominal(roots.angle[0], reference, nominal), tilt_range)
    corrected = solve_trajectories(furnace, stream, angle, surface or FlatStockLine(stock_line), effects, ode_rtol)
    if at_limit is not None:
        roots = roots._replace(residual=np.where(at_limit, np.abs(corrected.free_falling_point - goal),
                                                 roots.residual[0])[None, :])
    outcome = _outcome(reference, goal[None, :], roots, angle[None, :], corrected.status_code[None, :],
                       None if at_limit is None else at_limit[None, :])
    return Corrections(
        nominal_angle=nominal,
        corrected_angle=outcome.corrected_angle[0],
        reference_falling_point=reference.falling_point,
        target_falling_point=outcome.target_falling_point[0],
        status_code=outcome.status_code[0],
        residual=outcome.residual[0],
        reference_status_code=reference.status_code,
        **_landings(corrected, outcome),
        iterations=int(outcome.iterations[0]),
        converged=bool(outcome.converged[0]),
        search=search,
    )


def _landings(corrected: Trajectories, outcome: _Outcome) -> dict:
    """The fields of :class:`Corrections` whose trajectories are ``corrected``, already made; a
    collision or an extrapolated ``k`` only where the gear has a corrected angle in ``outcome``,
    since elsewhere ``corrected`` flew at an angle no gear is set to."""
    charged = np.isfinite(outcome.corrected_angle[0])
    return {"falling_point": corrected.falling_point, "wall_collision": corrected.wall_collision & charged,
            "collision_depth": np.where(charged, corrected.collision_depth, np.nan),
            "attenuation_extrapolated": corrected.attenuation_extrapolated & charged,
            "make_corrected": lambda: corrected}


def _lean_corrections(furnace, stream, nominal, setup: _Setup, goal, lean: _LeanRoots, stock_line,
                      tilt_range, search) -> Corrections | None:
    """The :class:`Corrections` of the scalar search when every gear is ``ok``: inside the tilt
    range, its last trajectory ``ok`` and clear of the wall (:func:`lands_clear`); else None. The
    trajectories are assembled from the last slides and flights when first read."""
    if not (_inside(lean.angle, tilt_range) and lands_clear(furnace, lean.slides, lean.flights, stock_line)):
        return None
    reference = setup.reference
    n = nominal.size
    streams = setup.launches.streams  # of Python floats
    extrapolated = [outside_fit(a, streams[d].fit_low, streams[d].fit_high) for d, a in zip(setup.which, lean.angle)]
    columns = {"corrected_angle": (float, lean.angle), "status_code": (int, [OK] * n),
               "residual": (float, lean.residual), "falling_point": (float, [flight[-1] for flight in lean.flights]),
               "wall_collision": (bool, [False] * n), "collision_depth": (float, [math.nan] * n),
               "attenuation_extrapolated": (bool, extrapolated)}
    return Corrections.of_columns(
        columns, nominal_angle=nominal, reference_falling_point=reference.falling_point, target_falling_point=goal,
        reference_status_code=reference.status_code,
        make_corrected=partial(flat_trajectories, furnace, stream, lean.slides, lean.flights),
        iterations=max(lean.iterations), converged=not any(lean.unconverged), search=search)


def corrections_at(furnace: Furnace, stream: Stream, nominal_angle, corrected_angle, stock_line: float,
                   reference_stock_line: float, effects: Effects = Effects(), ode_rtol: float = 1e-8,
                   tilt_range: tuple[float, float] = FULL_TILT, surface: BurdenSurface | None = None,
                   search: RootSearch | None = None) -> Corrections:
    """The :class:`Corrections` of gears set at ``corrected_angle`` [rad] by another rule (the
    profile match of :mod:`burden.model.matching`), as :func:`correct_angles` reports them.

    Each gear's target is the free falling point it reaches at its angle (so its residual is 0);
    a gear on the axis keeps its nominal angle; a gear on a limit of ``tilt_range`` [rad] is
    ``at_tilt_limit``. The other arguments are those of :func:`correct_angles`.
    """
    search = search or DEFAULT_SEARCH
    nominal, stream = _per_gear(nominal_angle, stream)
    reference = _setup(furnace, stream.rows(), tuple(nominal.tolist()), float(reference_stock_line), effects,
                       search.grid_step, ode_rtol).reference
    angle = np.where(np.isfinite(reference.kept), reference.kept, np.asarray(corrected_angle, dtype=float))
    corrected = solve_trajectories(furnace, stream, angle, surface or FlatStockLine(stock_line), effects, ode_rtol)
    none = np.zeros((1, nominal.size), dtype=bool)
    roots = _Roots(angle[None, :], np.zeros((1, nominal.size)), np.zeros((1, nominal.size), dtype=int), none, none)
    at_limit = ((angle <= tilt_range[0]) | (angle >= tilt_range[1])) & np.isnan(reference.kept)
    outcome = _outcome(reference, corrected.free_falling_point[None, :], roots, angle[None, :],
                       corrected.status_code[None, :], at_limit[None, :])
    return Corrections(nominal, outcome.corrected_angle[0], reference.falling_point, outcome.target_falling_point[0],
                       outcome.status_code[0], outcome.residual[0], reference.status_code,
                       **_landings(corrected, outcome),
                       iterations=0, converged=True, search=search)


def rising_branch_range(furnace: Furnace, stream: Stream, stock_line: float, effects: Effects = Effects(),
                        search: RootSearch | None = None, ode_rtol: float = 1e-8):
    """The first and the last angle [rad] of the rising branch of each stream entry's falling
    point at the flat ``stock_line`` [m], on the correction's bracketing grid (so the peak is
    the grid point below it: conservative). NaN where no angle on the grid lands."""
    search = search or DEFAULT_SEARCH
    rows = stream.rows()
    launches = _grid_launches(furnace, rows, effects, search.grid_step, ode_rtol)
    values = flat_landing(*launches.columns, stock_line, furnace.gravity)[1]
    branch = _rising_branch(launches.angles, values)
    found = np.isfinite(branch.start_value)
    return (np.where(found, launches.angles[branch.start], np.nan),
            np.where(found, launches.angles[branch.end], np.nan))


def _inside(angles, tilt_range) -> bool:
    """Whether every angle of a sequence of floats [rad] lies in ``tilt_range`` (a few gears:
    Python's min and max cost less than numpy's)."""
    low, high = tilt_range
    return low <= min(angles) and max(angles) <= high


def _held_in_tilt_range(angle, tilt_range):
    """The angles [rad] clipped to ``tilt_range``, and where they were (None when none was)."""
    if angle.ndim == 1 and _inside(angle.tolist(), tilt_range):
        return angle, None
    low, high = tilt_range
    outside = (angle < low) | (angle > high)
    if not outside.any():
        return angle, None
    return np.clip(angle, low, high), outside


@dataclass(frozen=True)
class CorrectionTable:
    """Corrected chute angles for many stock lines: rows are stock lines, columns gears.

    Attributes
    ----------
    stock_line : ndarray [m], shape ``(m,)``
    nominal_angle : ndarray [rad], shape ``(n,)``
    corrected_angle : ndarray [rad], shape ``(m, n)``
        NaN where the stream cannot reach the burden at all (see ``status_code``).
    status_code : ndarray of int, shape ``(m, n)``
        Index into :data:`GEAR_STATUS_NAMES`.
    reference_falling_point : ndarray [m], shape ``(n,)``
        ``L`` at the reference stock line and the nominal angle.
    target_falling_point : ndarray [m], shape ``(m, n)``
        ``L'`` of the target (:data:`TARGETS`); 0 for a gear that falls down the axis.
    residual : ndarray [m], shape ``(m, n)``
        ``|L(alpha') - L'|`` reached by the search (0 where it did not run).
    reference_status_code : ndarray of int, shape ``(n,)``
    iterations : ndarray of int, shape ``(m,)``
        Solver iterations used at each stock line (the largest over the gears).
    converged : ndarray of bool, shape ``(m,)``
        Every gear's search at that stock line met the tolerance within ``max_iterations``.
    search : RootSearch
    """

    stock_line: np.ndarray
    nominal_angle: np.ndarray
    corrected_angle: np.ndarray
    status_code: np.ndarray
    reference_falling_point: np.ndarray
    target_falling_point: np.ndarray
    residual: np.ndarray
    reference_status_code: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    search: RootSearch

    @property
    def status(self) -> list[list[str]]:
        """The status names, one list of gears per stock line."""
        return [[GEAR_STATUS_NAMES[c] for c in row] for row in self.status_code.tolist()]


def correct_angles_table(furnace: Furnace, stream: Stream, nominal_angle, stock_lines,
                         reference_stock_line: float, effects: Effects = Effects(),
                         search: RootSearch | None = None, ode_rtol: float = 1e-8, target: str = "eq12",
                         tilt_range: tuple[float, float] = FULL_TILT) -> CorrectionTable:
    """Correct each gear's chute angle for each of many stock lines at once (Sect. 3.4, Eq. 12).

    The answers are those of :func:`correct_angles` at each stock line; the work is vectorised
    over the stock lines, so a table of a thousand costs a small fraction of as many calls.

    Parameters
    ----------
    furnace : Furnace
    stream : Stream
        One entry per gear.
    nominal_angle : ndarray [rad], shape ``(n,)``
        The gears' angles in the charging matrix, set for the reference stock line.
    stock_lines : float or ndarray [m], shape ``(m,)``
        The stock lines ``h`` to correct for, each in (suspension point, bottom of the stack].
    reference_stock_line : float [m]
        The specified stock line ``h_ref`` (1.4 m in the paper).
    effects : Effects
        Falling points are taken on a flat stock line whatever ``effects.landing`` says.
    search : RootSearch, optional
        The defaults of :class:`RootSearch` when omitted.
    ode_rtol : float [-]
        Relative tolerance of the integrated chute motion (``effects.coriolis`` only).
    target : {"eq12", "path_line"}
        The closed-form target of :data:`TARGETS`.
    tilt_range : (float, float) [rad]
        The chute's tilt range: a corrected angle outside is held at the limit.

    Returns
    -------
    CorrectionTable
        Arrays shaped ``(stock lines, gears)``. It holds no trajectories: the wall collisions at
        the corrected angles come from :func:`burden.model.trajectory.solve_trajectories`.

    Examples
    --------
    >>> from burden.model import default_furnace
    >>> config = default_furnace()
    >>> sinter = Stream.of(config.material("sinter"), config.furnace, Effects())
    >>> table = correct_angles_table(config.furnace, sinter, np.radians([42.0, 35.0]), [1.4, 3.0], 1.4)
    >>> np.degrees(table.corrected_angle).round(2).tolist()
    [[42.0, 35.0], [35.18, 29.25]]
    """
    depths = np.atleast_1d(np.asarray(stock_lines, dtype=float))
    if depths.ndim != 1 or depths.size == 0:
        raise InvalidInput("stock_lines", "must be one stock line or a list of them")
    check_stock_line(furnace, depths, "stock_lines")
    check_stock_line(furnace, reference_stock_line, "reference_stock_line")
    search, nominal, stream, setup = _prepared(furnace, stream, nominal_angle, reference_stock_line, effects, search,
                                               ode_rtol)
    reference = setup.reference
    goal = target_falling_point(reference.falling_point, depths[:, None], reference_stock_line, furnace, target)
    known = np.where(depths[:, None] == reference_stock_line, reference.kept_at_reference, reference.kept)
    roots = _flat_roots(furnace, stream, setup, goal, known, depths, effects, search, ode_rtol)
    angle, at_limit = _held_in_tilt_range(_angle_or_nominal(roots.angle, reference, nominal), tilt_range)
    if at_limit is not None:
        rows, gears = np.nonzero(at_limit)
        reached = free_falling_point(furnace, stream.take(gears), angle[rows, gears], depths[rows], effects, ode_rtol)
        residual = roots.residual.copy()
        residual[rows, gears] = np.abs(reached - goal[rows, gears])
        roots = roots._replace(residual=residual)
    status = status_on_stock_line(furnace, stream, angle, depths[:, None], effects, ode_rtol)
    outcome = _outcome(reference, goal, roots, angle, status, at_limit)
    return CorrectionTable(depths, nominal, outcome.corrected_angle, outcome.status_code, reference.falling_point,
                           outcome.target_falling_point, outcome.residual, reference.status_code, outcome.iterations,
                           outcome.converged, search)


class _Reference(NamedTuple):
    """What the reference stock line gives each gear (cached, so read-only arrays)."""

    falling_point: np.ndarray
    past_peak: np.ndarray
    status_code: np.ndarray
    all_ok: bool
    kept: np.ndarray
    """The angle [rad] each gear keeps at every stock line without a search (the nominal one of
    a gear on the axis), NaN for the others."""
    kept_at_reference: np.ndarray
    """The same at the reference stock line, where every gear on its rising branch keeps its nominal angle."""


@lru_cache(maxsize=CACHE_SIZE)
def _reference(furnace, rows, nominal, reference_stock_line, effects, ode_rtol) -> _Reference:
    """The falling points at the nominal angles and the reference stock line, whether each nominal
    angle lies past the peak, and the trajectory status there.

    Past the peak, a step of 0.01 deg up lowers the falling point; where that step stalls (no
    falling point), a step of 0.01 deg down raises it instead. Keyed on hashable arguments:
    ``rows`` of :meth:`Stream.rows` and ``nominal`` as tuples.
    """
    stream, angles = Stream.of_rows(rows), np.array(nominal)
    n, step = angles.size, np.radians(0.01)
    values = free_falling_point(furnace, stream.tile(3), np.concatenate([angles, np.minimum(angles + step, np.pi / 2),
                                                                         np.maximum(angles - step, 0.0)]),
                                reference_stock_line, effects, ode_rtol)
    falling_point, ahead, behind = values[:n], values[n:2 * n], values[2 * n:]
    past_peak = np.where(np.isnan(ahead), behind > falling_point, ahead < falling_point)
    status = np.where(effective_length(furnace.chute, angles) > 0, OK, AXIS_FALL)  # as the trajectories say
    missing = np.isnan(falling_point)
    if missing.any():
        status[missing] = solve_trajectories(furnace, stream.take(missing), angles[missing],
                                             FlatStockLine(reference_stock_line), effects, ode_rtol).status_code
    axis = status == AXIS_FALL
    kept = np.where(axis, angles, np.nan)
    kept_at_reference = np.where(axis | ((status == OK) & ~past_peak), angles, np.nan)
    for array in (falling_point, past_peak, status, kept, kept_at_reference):
        array.flags.writeable = False
    return _Reference(falling_point, past_peak, status, bool(np.all(status == OK) and not past_peak.any()), kept,
                      kept_at_reference)


class _GridLaunches(NamedTuple):
    """The chute-tip launches (:func:`burden.model.trajectory.tip_launch`) of each distinct
    stream on the bracketing grid: they do not depend on the stock line."""

    angles: np.ndarray
    columns: tuple[np.ndarray, ...]
    angle_list: list[float]
    streams: tuple[Stream, ...]
    deepest_tip: float
    """The depth [m] of the lowest chute tip on the grid: a stock line below it leaves every tip above."""


def bracketing_grid(furnace: Furnace, grid_step: float) -> np.ndarray:
    """The angles [rad] of the root search's bracketing grid: from just past the chute's contact
    angle to 90 deg, ``grid_step`` [rad] apart."""
    return np.arange(furnace.chute.contact_angle + 1e-6, np.pi / 2, grid_step)


@lru_cache(maxsize=CACHE_SIZE)
def _grid_launches(furnace, rows, effects, grid_step, ode_rtol) -> _GridLaunches:
    """The :func:`bracketing_grid` and the launches on it, shaped (distinct streams, grid points),
    for the distinct ``rows`` of :meth:`Stream.rows`."""
    angles = bracketing_grid(furnace, grid_step)
    stream = Stream.of_rows(rows).expanded()
    columns = tuple(np.broadcast_to(c, (len(rows), angles.size)).copy()
                    for c in tip_launch(furnace, stream, angles, effects, ode_rtol))
    for array in (angles, *columns):
        array.flags.writeable = False
    return _GridLaunches(angles, columns, angles.tolist(), tuple(Stream(*row) for row in rows), float(columns[1].max()))


class _Setup(NamedTuple):
    """What a matrix, a furnace and the settings give whatever the measured stock line."""

    reference: _Reference
    launches: _GridLaunches
    which: list[int]
    """For each gear, the index of its stream among the distinct ones (the rows of ``launches``)."""
    gears: tuple[tuple[int, ...], ...]
    """For each distinct stream, the gears that charge it."""


_FLOAT = np.dtype(float)


def _per_gear(nominal_angle, stream: Stream) -> tuple[np.ndarray, Stream]:
    """The nominal angles [rad] as an array and the stream broadcast to them; a chain's are both
    already (:meth:`burden.model.BurdenChain.gears`), and are taken without a numpy call."""
    if type(nominal_angle) is np.ndarray and nominal_angle.dtype is _FLOAT and nominal_angle.ndim == 1:
        nominal = nominal_angle
    else:
        nominal = np.atleast_1d(np.asarray(nominal_angle, dtype=float))
        if nominal.ndim != 1:
            raise InvalidInput("nominal_angle",
                               f"must be a list of angles [rad], one per gear, not of shape {nominal.shape}")
    if not nominal.size:
        raise InvalidInput("nominal_angle", "must hold one angle [rad] per gear, at least one")
    if type(stream.friction) is np.ndarray and stream.friction.shape == nominal.shape:
        return nominal, stream
    if np.size(stream.friction) not in (1, nominal.size):
        raise InvalidInput("stream", f"has {np.size(stream.friction)} entries for {nominal.size} gears: "
                                     "one per gear, or one for all")
    return nominal, stream.broadcast(nominal.size)


def _prepared(furnace, stream, nominal_angle, reference_stock_line, effects, search, ode_rtol):
    """The search, the nominal angles [rad], the stream broadcast to the gears and the cached
    setup of one correction (single stock line or table)."""
    search = search or DEFAULT_SEARCH
    nominal, stream = _per_gear(nominal_angle, stream)
    setup = _setup(furnace, stream.rows(), tuple(nominal.tolist()), float(reference_stock_line), effects,
                   search.grid_step, ode_rtol)
    return search, nominal, stream, setup


@lru_cache(maxsize=CACHE_SIZE)
def _setup(furnace, rows, nominal, reference_stock_line, effects, grid_step, ode_rtol) -> _Setup:
    """One cache lookup per correction: keyed on the furnace, the gears' stream rows
    (:meth:`Stream.rows`) and nominal angles, the reference stock line, the effects and the
    search's grid. The launches are cached apart too, to be shared by matrices of the same streams."""
    distinct = tuple(dict.fromkeys(rows))
    which = [distinct.index(row) for row in rows]
    return _Setup(_reference(furnace, rows, nominal, reference_stock_line, effects, ode_rtol),
                  _grid_launches(furnace, distinct, effects, grid_step, ode_rtol), which,
                  tuple(tuple(i for i, d in enumerate(which) if d == stream) for stream in range(len(distinct))))


class _Roots(NamedTuple):
    """The root search's answers, shaped (stock lines, gears)."""

    angle: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    unconverged: np.ndarray
    unreachable: np.ndarray


class _LeanRoots(NamedTuple):
    """The scalar search's answers, one entry per gear, with each gear's last
    :class:`burden.model.trajectory.Slide` and flight (:func:`burden.model.trajectory.flat_flight`)."""

    angle: tuple[float, ...]
    residual: tuple[float, ...]
    iterations: tuple[int, ...]
    unconverged: tuple[bool, ...]
    slides: tuple
    flights: tuple

    def roots(self) -> _Roots:
        """The answers as the vectorised search gives them, shaped (1, gears)."""
        angle, residual, iterations, unconverged = (np.array([column]) for column in self[:4])
        return _Roots(angle, residual, iterations, unconverged, np.zeros_like(unconverged))


def _lean_roots(furnace, setup: _Setup, target, at_reference, stock_line, effects, search, ode_rtol):
    """:func:`_scalar_roots` where it applies: every reference trajectory ``ok``, no nominal
    angle past the peak, no ``coriolis``; ``None`` elsewhere."""
    if effects.coriolis or not setup.reference.all_ok:
        return None
    try:
        return _scalar_roots(furnace, setup, target, at_reference, stock_line, effects, search, ode_rtol)
    except BurdenError:
        raise
    except ValueError:  # a square root below zero on floats: a stall or a buried tip inside a bracket
        return None


def _scalar_roots(furnace, setup: _Setup, target, at_reference, stock_line, effects, search,
                  ode_rtol) -> _LeanRoots | None:
    """The root search on Python floats, for one stock line with every target on its rising
    branch; ``None`` when a target is not on its branch (the vectorised search handles it).

    At the reference stock line (``at_reference``) each gear's root is its nominal angle: no search.
    The flights to the stock line are evaluated on the whole grid in one vectorised pass from
    the cached launches (cheaper than point by point, docs/speed.md); each distinct stream's
    grid is then scanned only up to the first point at or above its largest target, and each
    gear's bracket on it is the one the whole grid gives (:func:`_solve`). The slides are
    checked, so that :func:`burden.model.trajectory.lands_clear` reads their stalls.
    """
    launches = setup.launches
    # Unchecked when every tip lies above the stock line: the checks would change nothing.
    checked = stock_line <= launches.deepest_tip
    values = flat_landing(*launches.columns, stock_line, furnace.gravity, checked)[1].tolist()
    branches = [_scan_rising_branch(stream_values, max(map(target.__getitem__, gears)))
                for stream_values, gears in zip(values, setup.gears)]
    if None in branches:
        return None
    step, error_estimate, first_rule = choose(ROOT_METHODS, search.method, "numerics.root_method")
    grid = launches.angle_list
    nominal = setup.reference.kept_at_reference.tolist() if at_reference else None
    falling_points = [partial(_flight_on_floats, furnace, stream, stock_line, effects, ode_rtol)
                      for stream in launches.streams]
    answers = []
    for i, (d, goal) in enumerate(zip(setup.which, target)):
        falling_point, stream_values, (start, reach) = falling_points[d], values[d], branches[d]
        if nominal is not None:
            answers.append((nominal[i], 0.0, 0, False, *falling_point(nominal[i])[1]))
            continue
        if goal < stream_values[start]:
            return None
        hi = bisect.bisect_left(stream_values, goal, start, reach + 1)  # values rise from start to reach
        lo = max(hi - 1, start)
        f_lo, f_hi = stream_values[lo] - goal, stream_values[hi] - goal
        first = None
        # The window of the first trial lies on the rising branch: it rises from start to hi + 1.
        if first_rule and start < lo and hi + 1 < len(grid) and stream_values[hi + 1] > stream_values[hi]:
            trial = first_rule(grid[lo - 1:hi + 2], stream_values[lo - 1:hi + 2], goal)
            if grid[lo] < trial < grid[hi]:  # else the method's step, as in _first_trial
                first = trial
        angle, residual, iterations, active, state = _refine(falling_point, goal, grid[lo], grid[hi], f_lo, f_hi,
                                                             search, step, error_estimate, first)
        answers.append((angle, residual, iterations, active, *(state or falling_point(grid[hi])[1])))
    return _LeanRoots(*zip(*answers))


def _flight_on_floats(furnace, stream, stock_line, effects, ode_rtol, angle):
    """The falling point [m] of one stream entry of Python floats at ``angle`` [rad] on the flat
    ``stock_line`` [m], and the checked slide and the unchecked flight it comes from."""
    s = chute_slide(furnace, stream, angle, effects, ode_rtol, True, SCALAR_MATH)
    flight = flat_flight(furnace, s, stock_line, False, SCALAR_MATH)
    return flight[-1], (s, flight)


def _scan_rising_branch(values, goal):
    """The indices of the first finite value and of the first at or above ``goal``, if the values
    rise strictly from one to the other; ``None`` when the rising branch (or the grid) ends first."""
    start = None
    for i, value in enumerate(values):
        if start is None:
            if math.isnan(value):
                continue
            start = i
        elif not value > values[i - 1]:
            return None
        if value >= goal:
            return start, i
    return None


def _refine(falling_point, goal, lo, hi, f_lo, f_hi, search, step, error_estimate, first=None):
    """One gear's bracket refined on Python floats, as :func:`_solve` does for arrays.

    ``falling_point(angle)`` gives ``L`` [m] and what it computed on the way, ``goal`` is ``L'``
    [m]; ``first`` is the first trial [rad] (the rule of :func:`_first_trial`), None for the
    method's step. Returns the angle [rad], ``|L - L'|`` [m] there, the iterations, whether it is
    still short of the tolerance, and what ``falling_point`` computed at the angle (None without an
    iteration).
    """
    angle, f_angle, state = hi, f_hi, None
    active = f_lo < 0 < f_hi
    last_side = 0
    iterations = 0
    while active and iterations < search.max_iterations:
        iterations += 1
        trial = first if iterations == 1 and first is not None else step(lo, hi, f_lo, f_hi, SCALAR_MATH)
        reached, state = falling_point(trial)
        f_trial = reached - goal
        if f_trial < 0:
            # Illinois: when the same end is replaced twice running, halve the value at the other.
            if last_side < 0:
                f_hi = 0.5 * f_hi
            lo, f_lo, last_side = trial, f_trial, -1
        elif f_trial >= 0:
            if last_side > 0:
                f_lo = 0.5 * f_lo
            hi, f_hi, last_side = trial, f_trial, 1
        angle, f_angle = trial, f_trial
        error = error_estimate(lo, hi, f_lo, f_hi, f_trial)
        active = not error < search.tolerance and f_trial != 0 and hi - lo >= search.tolerance
    return angle, abs(f_angle), iterations, active, state


def _flat_roots(furnace, stream, setup: _Setup, target, known, stock_lines, effects, search, ode_rtol) -> _Roots:
    """The root search vectorised over flat stock lines [m] and gears, on the whole bracketing grid.

    ``target`` and ``known`` (an angle known without a search, or NaN) are shaped (stock lines,
    gears); the grid is evaluated once per distinct stream.
    """
    # Unchecked when every tip lies above every stock line: the checks would change nothing.
    checked = stock_lines.min() <= setup.launches.deepest_tip
    values = flat_landing(*setup.launches.columns, stock_lines[:, None, None], furnace.gravity, checked)[1]
    streams, depths = stream.tile(stock_lines.size), np.repeat(stock_lines, target.shape[1])
    def stencil(rows, angles):
        return free_falling_point(furnace, streams.take(rows).expanded(), angles, depths[rows, None], effects, ode_rtol)

    def trial(angles):
        return free_falling_point(furnace, streams, angles, depths, effects, ode_rtol, checked=False)

    return _grid_roots(setup, target, known, values, stencil, trial, search)


def _surface_roots(furnace, stream, setup: _Setup, target, known, surface, effects, search, ode_rtol) -> _Roots:
    """The root search of :func:`_flat_roots` for one stock line, on the free falling points of
    the flights to a burden ``surface`` (:class:`burden.model.landing.BurdenSurface`)."""
    def landing(streams, angles):
        return solve_trajectories(furnace, streams, angles, surface, effects, ode_rtol).free_falling_point

    firsts = [setup.which.index(d) for d in range(len(setup.launches.streams))]
    values = landing(stream.take(firsts).expanded(), setup.launches.angles)
    return _grid_roots(setup, target, known, values[None], lambda rows, angles: landing(
        stream.take(rows).expanded(), angles), lambda a: landing(stream, a), search)


def _grid_roots(setup: _Setup, target, known, values, stencil, trial, search) -> _Roots:
    """The rising branch of each row of ``values`` (falling points on the grid, shaped (stock
    lines, distinct streams, grid)), the peaks refined with ``stencil(rows, angles)`` where a
    target lies above them, and the roots refined with ``trial(angles)`` (one angle per gear of
    each stock line). Gears with a ``known`` angle take it without a search."""
    m, n = target.shape
    distinct = values.shape[1]
    branch = _rising_branch(setup.launches.angles, values.reshape(m * distinct, -1))
    branch = branch.take((np.arange(m)[:, None] * distinct + np.array(setup.which)).ravel())
    target, known = target.ravel(), known.ravel()
    given = np.isfinite(known)
    unreachable = branch.unreachable(target) & ~given
    branch = _refine_peaks(branch, (target > branch.peak_value) & ~given, stencil)
    answers = _solve(branch, target, ~unreachable, known, search, trial)
    return _Roots(*(x.reshape(m, n) for x in (*answers, unreachable)))


def _angle_or_nominal(angle, reference: _Reference, nominal):
    """The search's angle where there is a reference falling point and an answer, else the nominal one."""
    return np.where(np.isfinite(reference.falling_point) & np.isfinite(angle), angle, nominal)


class _Outcome(NamedTuple):
    corrected_angle: np.ndarray
    target_falling_point: np.ndarray
    status_code: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray


def _outcome(reference: _Reference, target, roots: _Roots, angle, trajectory_status, at_limit=None) -> _Outcome:
    """The gear statuses, in order: the reference trajectory's (a gear on the axis takes its
    corrected trajectory's), the corrected trajectory's, ``at_tilt_limit``, ``unreachable``,
    ``nominal_past_peak``; angles and residuals only where the gear is charged: both trajectories
    ``ok``, or both on the axis.
    """
    iterations, converged = roots.iterations.max(axis=1), ~roots.unconverged.any(axis=1)
    reference_status = reference.status_code
    axis = reference_status == AXIS_FALL
    charged = np.where(axis, trajectory_status == AXIS_FALL, (trajectory_status == OK) & (reference_status == OK))
    held = np.zeros(angle.shape, dtype=bool) if at_limit is None else at_limit
    status = np.where((reference_status != OK) & ~axis, reference_status,
                      np.where(trajectory_status != OK, trajectory_status,
                               np.where(held, AT_TILT_LIMIT,
                                        np.where(roots.unreachable, UNREACHABLE,
                                                 np.where(reference.past_peak, NOMINAL_PAST_PEAK, OK)))))
    return _Outcome(
        corrected_angle=np.where(charged, angle, np.nan),
        target_falling_point=np.where(axis, 0.0, np.where(np.isfinite(reference.falling_point), target, np.nan)),
        status_code=status,
        residual=np.where(charged, roots.residual, np.nan),
        iterations=iterations,
        converged=converged,
    )


BOTTOM_ROUNDING_M = 1e-9
"""A stock line [m] this far below the stack's bottom is at the bottom (the sum's rounding)."""


def inside_furnace(furnace: Furnace, depth):
    """Whether a stock line [m] (or each of an array of them) lies in (suspension point, bottom of the
    stack]; a NaN does not."""
    # The bottom as typed: H_h + H_s rounds below it (1.7 + 12.6 is 14.299999999999999).
    return (furnace.chute.suspension_depth < depth) & (depth <= furnace.bottom_depth + BOTTOM_ROUNDING_M)


def check_stock_line(furnace: Furnace, depth, name: str = "stock_line", hint: str = ""):
    """Refuse a stock line [m] (or any of an array of them) outside (suspension point, bottom of the
    stack], the reason followed by ``hint`` (the likely slip of a unit)."""
    inside = inside_furnace(furnace, depth)
    if not (inside.all() if isinstance(inside, np.ndarray) else inside):
        top, bottom = furnace.chute.suspension_depth, furnace.bottom_depth
        got = "" if isinstance(inside, np.ndarray) else f", got {shown(depth)}"
        raise InvalidInput(name, f"must lie in ({top:g}, {bottom:g}] m: between the chute's "
                                 f"suspension point and the bottom of the stack{got}{hint}")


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


def _solve(branch: _Branch, target, reachable, known, search: RootSearch, falling_point):
    """Bracket each reachable target on the grid, then refine it with the chosen method.

    Returns the angles [rad], the residuals ``|L - L'|`` [m], the iterations each row used and
    whether each is still short of the tolerance. Unreachable targets get the nearest feasible
    angle, and the residual there; rows with a ``known`` angle (not NaN) take it, with no iteration
    and a residual of 0.
    """
    values, grid = branch.values, branch.grid
    rows = np.arange(values.shape[0])
    with np.errstate(invalid="ignore"):
        above = values >= target[:, None]  # False before the branch, where every value is NaN
    # The branch rises: the first value at or above the target is the bracket's, if the branch holds it.
    first_above = np.argmax(above, axis=1)
    on_grid = above[rows, first_above] & (first_above <= branch.end)
    hi_index = np.where(on_grid, first_above, branch.end)
    lo_index = np.maximum(hi_index - 1, branch.start)
    lo = np.where(on_grid, grid[lo_index], grid[branch.end])
    hi = np.where(on_grid, grid[hi_index], branch.peak)
    f_lo = np.where(on_grid, values[rows, lo_index], values[rows, branch.end]) - target
    f_hi = np.where(on_grid, values[rows, hi_index], branch.peak_value) - target

    step, error_estimate, first_rule = choose(ROOT_METHODS, search.method, "numerics.root_method")
    with np.errstate(invalid="ignore", divide="ignore"):
        first = step(lo, hi, f_lo, f_hi)
        if first_rule:
            # Four grid points around a grid bracket, all on the rising branch (the scalar search's rule).
            windowed = on_grid & (lo_index > branch.start) & (hi_index < branch.end)
            window = np.clip(lo_index[:, None] + np.arange(-1, 3), 0, grid.size - 1)
            first = np.where(windowed, _first_trial(first_rule, grid[window].T, values[rows[:, None], window].T,
                                                    target, lo, hi, f_lo, f_hi, step), first)
    given = np.isfinite(known)
    active = reachable & ~given & (f_lo < 0) & (f_hi > 0)

    def going(lo, hi, f_lo, f_hi, f_trial):
        error = error_estimate(lo, hi, f_lo, f_hi, f_trial)
        return ~(error < search.tolerance) & (f_trial != 0) & (hi - lo >= search.tolerance)

    narrowed = narrow_brackets(lambda angles: falling_point(angles) - target, lo, hi, f_lo, f_hi, active, step,
                               going, search.max_iterations, first)
    angle, f_angle = narrowed.last, narrowed.f_last

    below = target < branch.start_value
    nearest = np.where(below, grid[branch.start], branch.peak)
    angle = np.where(given, known, np.where(reachable, angle, nearest))
    missed = np.where(below, branch.start_value, branch.peak_value) - target  # how far the nearest angle lands off
    residual = np.where(given, 0.0, np.abs(np.where(reachable, f_angle, missed)))
    return angle, residual, narrowed.iterations, narrowed.active


def _first_trial(rule, angles, values, goal, lo, hi, f_lo, f_hi, step):
    """The first trial angle [rad] of a bracket ``[lo, hi]`` of grid points: ``rule`` on the four
    grid ``angles`` around it and their falling points ``values`` [m], where it lands inside the
    bracket, else the method's ``step`` (arrays; the scalar search tests the bracket itself)."""
    trial = rule(angles, values, goal)
    return np.where((trial > lo) & (trial < hi), trial, step(lo, hi, f_lo, f_hi))


def _inverse_cubic(angles, values, goal):
    """The angle [rad] where the cubic through the points ``(value, angle)`` reaches ``goal`` [m]
    (inverse interpolation: the falling point rises strictly on the rising branch)."""
    x0, x1, x2, x3 = angles
    y0, y1, y2, y3 = values
    d0, d1, d2, d3 = goal - y0, goal - y1, goal - y2, goal - y3
    return (x0 * (d1 * d2 * d3) / ((y0 - y1) * (y0 - y2) * (y0 - y3))
            + x1 * (d0 * d2 * d3) / ((y1 - y0) * (y1 - y2) * (y1 - y3))
            + x2 * (d0 * d1 * d3) / ((y2 - y0) * (y2 - y1) * (y2 - y3))
            + x3 * (d0 * d1 * d2) / ((y3 - y0) * (y3 - y1) * (y3 - y2)))


def _secant_distance(lo, hi, f_lo, f_hi, f_trial):
    """Distance to the root [rad] estimated from the last residual and the bracket's slope."""
    return abs(f_trial) * (hi - lo) / abs(f_hi - f_lo)


def _bracket_width(lo, hi, f_lo, f_hi, f_trial):
    return hi - lo


ROOT_METHODS = {"illinois": (illinois_step, _secant_distance, _inverse_cubic),
                "bisection": (bisection_step, _bracket_width, None)}
"""Bracketing methods: a step rule mapping a bracket ``[lo, hi]`` and its end values to a trial
angle (floats with ``xp=SCALAR_MATH``, or arrays), the error estimate [rad] that is compared
with the tolerance, and the rule of the first trial from four grid points around the bracket
(:func:`_first_trial`; None: the step's). Inside a bracket ``f_lo < 0 <= f_hi``, so neither
divides by zero. The Illinois search starts from inverse cubic interpolation, whose error on the
paper's matrix is a tenth of the tolerance or less, so most gears need one evaluation; the
bisection stays the paper's dichotomy."""

DEFAULT_SEARCH = RootSearch()
"""The settings used when a correction is given none (immutable, so shared)."""

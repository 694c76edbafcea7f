"""Free flight from the chute tip and where it ends (Eq. 3; docs/model.md, "Landing, wall and hard regimes").

The paper lands the stream on a flat stock line. The ``surface`` landing goes beyond the paper
and finds the first crossing of the trajectory with the current burden surface. Either way the
stream may meet the furnace wall first; it then runs down the wall and lands there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from .brackets import illinois_step, narrow_brackets
from .errors import InvalidInput
from .furnace import Furnace

FLIGHT_SAMPLES = 48
"""Samples along a flight used to bracket a crossing before regula falsi narrows it."""
CROSSING_STEPS = 60
"""Iteration cap of the regula falsi that narrows a crossing's bracket; it stops far earlier."""
TIME_TOLERANCE = 1e-10
"""Width of the final bracket of a crossing, relative to the flight time [-]."""


def _scalar_where(condition, x, y):
    return x if condition else y


SCALAR_MATH = SimpleNamespace(sin=math.sin, cos=math.cos, sqrt=math.sqrt, hypot=math.hypot, isnan=math.isnan,
                              where=_scalar_where)
"""The few numpy functions the shared equations call, for Python floats (numpy's names).

The equations take ``xp=np`` for arrays or ``xp=SCALAR_MATH`` for floats: one body serves the
vectorised solvers and the scalar root search of the correction, where numpy's cost per call
would dominate. ``sqrt`` raises ``ValueError`` below zero where numpy gives NaN: a caller on
floats takes that as a case for the vectorised path.
"""


def fall_time(vertical_speed, drop, gravity=9.81, xp=np):
    """Flight time [s] over a positive ``drop`` [m]: the root of ``Y = v_z t + g t^2/2`` (Eq. 3).

    Written as ``2Y/(v_z + sqrt(v_z^2 + 2 g Y))``, which keeps its precision for small drops.

    Parameters
    ----------
    vertical_speed : float or ndarray [m/s]
    drop : float or ndarray [m]
    gravity : float [m/s^2]
    xp : numpy or SCALAR_MATH
    """
    return 2.0 * drop / (vertical_speed + xp.sqrt(vertical_speed * vertical_speed + 2.0 * gravity * drop))


def flight_radius(radius, radial_speed, tangential_speed, time, xp=np):
    """Radius [m] after ``time`` [s] of free flight, ``sqrt((r_tip + v_r t)^2 + (Omega r_tip t)^2)`` (Eq. 3).

    Parameters
    ----------
    radius : float or ndarray [m]
        At the launch.
    radial_speed, tangential_speed : float or ndarray [m/s]
    time : float or ndarray [s]
    xp : numpy or SCALAR_MATH
    """
    return xp.hypot(radius + radial_speed * time, tangential_speed * time)


def flight_depth(depth, vertical_speed, time, gravity=9.81):
    """Depth [m] after ``time`` [s] of free flight, ``z_tip + v_z t + g t^2/2`` (Eq. 3); floats or arrays."""
    return depth + vertical_speed * time + 0.5 * gravity * (time * time)


@dataclass(frozen=True)
class Launch:
    """Position [m] and velocity [m/s] of the stream as it leaves the chute, per stream."""

    radius: np.ndarray
    depth: np.ndarray
    radial_speed: np.ndarray
    tangential_speed: np.ndarray
    vertical_speed: np.ndarray

    def expanded(self) -> Launch:
        """The same launch with a trailing axis, to evaluate many times per stream."""
        return Launch(*(np.asarray(v)[..., None] for v in vars(self).values()))

    def position(self, time, gravity=9.81):
        """Radius and depth [m] after ``time`` [s] of free flight (Eq. 3).

        ``r = sqrt((r_tip + v2 sin(alpha) t)^2 + (Omega r_tip t)^2)``,
        ``z = z_tip + v2 cos(alpha) t + g t^2/2``.
        """
        radius = flight_radius(self.radius, self.radial_speed, self.tangential_speed, time)
        return radius, flight_depth(self.depth, self.vertical_speed, time, gravity)

    def time_to_depth(self, depth, gravity=9.81):
        """Flight time [s] to ``depth`` [m]: the root of ``Y = v_z t + g t^2/2`` (Eq. 3).

        Zero where ``depth`` is at or above the launch (see :func:`fall_time`).
        """
        drop = np.maximum(depth - self.depth, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(drop > 0, fall_time(self.vertical_speed, drop, gravity), 0.0)


@dataclass(frozen=True)
class FlatStockLine:
    """A flat burden surface at ``depth`` [m] (the paper's landing)."""

    depth: float

    def __post_init__(self):
        # A NaN depth would give a flight of no time: a falling point at the chute tip, status ok.
        if not (math.isfinite(self.depth) if isinstance(self.depth, float) else np.isfinite(self.depth).all()):
            raise InvalidInput("depth", "must be a finite number [m]")

    def depth_at(self, radius):
        return np.zeros(np.shape(radius)) + self.depth


@dataclass(frozen=True)
class BurdenSurface:
    """A burden surface given on a radial grid: ``depth`` [m] at ``radius`` [m], ``radius`` rising."""

    radius: np.ndarray
    depth: np.ndarray

    def __post_init__(self):
        if not (np.isfinite(self.radius).all() and np.isfinite(self.depth).all()):
            raise InvalidInput("surface", "radius and depth must be finite numbers [m]")

    def depth_at(self, radius):
        return np.interp(radius, self.radius, self.depth)


@dataclass(frozen=True)
class Arrival:
    """Where each flight ends. See :class:`burden.model.trajectory.Trajectories` for the fields."""

    time: np.ndarray
    radius: np.ndarray
    free_radius: np.ndarray
    depth: np.ndarray
    wall_collision: np.ndarray
    collision_depth: np.ndarray


def land(furnace: Furnace, launch: Launch, landing) -> Arrival:
    """Follow each flight to the landing surface or the wall, whichever it meets first."""
    g = furnace.gravity
    t_free = _free_landing_time(launch, landing, g)
    r_free, z_free = launch.position(t_free, g)
    # The wall is nowhere narrower than the throat: a flight ending inside it never touched it.
    maybe = r_free >= furnace.throat_radius
    if not np.any(maybe):
        no = np.zeros(np.shape(r_free), dtype=bool)
        return Arrival(t_free, r_free, r_free, z_free, no, np.full(np.shape(r_free), np.nan))
    t_wall, hits_wall = _wall_time(furnace, launch, np.where(maybe, t_free, 0.0))
    hits_wall = hits_wall & maybe & (t_wall < t_free)
    wall_depth = launch.position(t_wall, g)[1]
    end_depth = np.where(hits_wall, _depth_at_wall(landing, wall_depth), z_free)
    return Arrival(
        time=np.where(hits_wall, t_wall, t_free),
        radius=np.where(hits_wall, furnace.wall_radius(end_depth), r_free),
        free_radius=r_free,
        depth=end_depth,
        wall_collision=hits_wall,
        collision_depth=np.where(hits_wall, wall_depth, np.nan),
    )


def _free_landing_time(launch: Launch, landing, gravity):
    if isinstance(landing, FlatStockLine):
        return launch.time_to_depth(landing.depth, gravity)
    t_hi = launch.time_to_depth(np.max(landing.depth), gravity) * (1 + 1e-9) + 1e-12

    def below_surface(t):
        r, z = (launch.expanded() if np.ndim(t) > np.ndim(launch.radius) else launch).position(t, gravity)
        return z - landing.depth_at(r)

    t_cross, found = first_crossing(below_surface, t_hi)
    return np.where(found, t_cross, t_hi)


def _wall_time(furnace: Furnace, launch: Launch, t_end):
    """First time each flight reaches the wall before ``t_end`` [s]."""

    def beyond_wall(t):
        r, z = (launch.expanded() if np.ndim(t) > np.ndim(launch.radius) else launch).position(t, furnace.gravity)
        return r - furnace.wall_radius(z)

    return first_crossing(beyond_wall, t_end)


def _depth_at_wall(landing, wall_depth):
    if isinstance(landing, FlatStockLine):
        return landing.depth_at(wall_depth)
    return np.maximum(landing.depth[-1], wall_depth)


def first_crossing(gap, t_hi, samples=FLIGHT_SAMPLES, steps=CROSSING_STEPS):
    """First ``t`` in ``(0, t_hi]`` where ``gap(t)`` turns non-negative, per flight.

    ``gap`` takes times shaped like ``t_hi`` or with one more trailing axis. The flight is
    sampled at ``samples`` points; the first bracketing interval is then narrowed by regula falsi
    with the Illinois rule until it is below :data:`TIME_TOLERANCE` of the flight time.

    Returns
    -------
    time : ndarray [s]
        The upper end of the final bracket (where ``gap >= 0``); ``t_hi`` where none is found.
    found : ndarray of bool
    """
    t_hi = np.asarray(t_hi, dtype=float)
    grid = t_hi[..., None] * np.linspace(0.0, 1.0, samples)
    values = gap(grid)
    inside = values >= 0
    found = inside.any(axis=-1)
    first = np.argmax(inside, axis=-1)
    below = np.maximum(first - 1, 0)[..., None]
    lo = np.take_along_axis(grid, below, -1)[..., 0]
    hi = np.take_along_axis(grid, first[..., None], -1)[..., 0]
    g_lo = np.take_along_axis(values, below, -1)[..., 0]
    g_hi = np.take_along_axis(values, first[..., None], -1)[..., 0]
    tolerance = TIME_TOLERANCE * np.maximum(t_hi, 1e-12)

    def going(lo, hi, g_lo, g_hi, g_trial):
        return hi - lo > tolerance

    narrowed = narrow_brackets(gap, lo, hi, g_lo, g_hi, found & (first > 0) & going(lo, hi, g_lo, g_hi, None),
                               illinois_step, going, steps)
    return np.where(found, narrowed.hi, t_hi), found

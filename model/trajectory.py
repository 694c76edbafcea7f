"""Burden trajectory: impact on the chute, sliding, free flight (paper Eqs. 1-3, 5-11;
docs/model.md, "Trajectory" and "Landing, wall and hard regimes").

All functions are vectorised: chute angles and per-stream parameters broadcast together, so one
call serves every gear of a charging matrix. The equations the correction's root search calls
(:func:`chute_slide`, :func:`flat_flight` and what they call) also take ``xp=SCALAR_MATH`` and
Python floats: one body of each equation for both (docs/speed.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from itertools import chain
from typing import NamedTuple

import numpy as np

from . import chute_ode
from .effects import ATTENUATION_MODELS, ROTATION_TERMS, Effects
from .errors import InvalidInput, choose
from .furnace import Chute, Furnace, chute_geometry
from .landing import Launch, fall_time, flight_depth, flight_radius, land
from .materials import Material, initial_velocity, outside_fit

STATUS_NAMES = ("ok", "axis_fall", "tip_buried", "attenuation_nonpositive", "stalled")
"""Trajectory statuses, indexed by :attr:`Trajectories.status_code`.

- ``ok``: the stream slides down the chute and flies to the landing.
- ``axis_fall``: ``l_beta <= 0`` (below ``atan(e/l)``): the stream misses the chute and falls
  down the axis, so its falling point is 0 at every stock line (centre charging).
- ``tip_buried``: the burden surface is at or above the chute tip; nothing can be charged.
- ``attenuation_nonpositive``: the attenuation fit gives ``k <= 0`` at this (extrapolated) angle.
- ``stalled``: the speed on the chute reaches zero (``v^2 <= 0``): the burden stays on the chute.
"""
OK, AXIS_FALL, TIP_BURIED, ATTENUATION_NONPOSITIVE, STALLED = range(len(STATUS_NAMES))
MOVING = (OK, AXIS_FALL)


@dataclass(frozen=True)
class Stream:
    """What the trajectory needs of the burden, one entry per stream (broadcasts with angles).

    Parameters
    ----------
    initial_velocity : ndarray [m/s]
    friction : ndarray [-]
    k_intercept, k_per_radian : ndarray [-], [1/rad]
        The attenuation law ``k(alpha)`` chosen by the effects.
    fit_low, fit_high : ndarray [rad]
        Where that law is fitted; outside it is extrapolated.
    """

    initial_velocity: np.ndarray
    friction: np.ndarray
    k_intercept: np.ndarray
    k_per_radian: np.ndarray
    fit_low: np.ndarray
    fit_high: np.ndarray

    @classmethod
    def of(cls, materials: Material | Sequence[Material], furnace: Furnace, effects: Effects) -> Stream:
        """The stream of one material, or one entry per material of a sequence."""
        single = isinstance(materials, Material)
        items = [materials] if single else list(materials)
        if not items:
            raise InvalidInput("materials", "must hold at least one material")
        law = choose(ATTENUATION_MODELS, effects.attenuation, "effects.attenuation")
        rows = []
        for m in items:
            k0, k1, (lo, hi) = law(m, effects)
            v0 = initial_velocity(m, furnace.feeder.throttle_opening, furnace.feeder.pipe_diameter)
            rows.append((v0 if effects.initial_velocity else 0.0, m.friction, k0, k1, lo, hi))
        columns = np.array(rows, dtype=float).T
        if single:
            columns = columns[:, 0]
        return cls(*columns)

    @classmethod
    def of_rows(cls, rows: Sequence[tuple[float, ...]]) -> Stream:
        """The stream with one entry per row of :meth:`rows`."""
        return cls(*np.array(rows, dtype=float).reshape(len(rows), len(STREAM_FIELDS)).T)

    def rows(self) -> tuple[tuple[float, ...], ...]:
        """One tuple of Python floats per entry, in the order of the fields: hashable, and the
        form the scalar root search of the correction reads (see :func:`free_falling_point`).
        Kept once made: a stream's arrays are never changed."""
        return self._rows

    @cached_property
    def _rows(self) -> tuple[tuple[float, ...], ...]:
        return tuple(zip(*(np.atleast_1d(v).tolist() for v in self._fields())))

    def _fields(self):
        return (getattr(self, name) for name in STREAM_FIELDS)

    def _map(self, change) -> Stream:
        return Stream(*(change(np.asarray(v, dtype=float)) for v in self._fields()))

    def broadcast(self, n: int) -> Stream:
        """The same stream as ``n`` entries (a single material repeated)."""
        return self if np.shape(self.friction) == (n,) else self._map(lambda v: np.full(n, v))

    def expanded(self) -> Stream:
        """With a trailing axis, to broadcast each entry against a grid of angles."""
        return self._map(lambda v: v[..., None])

    def take(self, rows) -> Stream:
        """The entries at ``rows``."""
        return self._map(lambda v: v[rows])

    def tile(self, reps: int) -> Stream:
        """The entries repeated ``reps`` times end to end."""
        return self._map(lambda v: np.tile(v, reps))

    def attenuation(self, chute_angle):
        """``k(alpha)`` [-] (Eqs. 9-11, or the constant ``k``); floats or arrays."""
        return self.k_intercept + self.k_per_radian * chute_angle

    def extrapolated(self, chute_angle):
        """True where ``chute_angle`` lies outside the attenuation fit."""
        return outside_fit(chute_angle, self.fit_low, self.fit_high)


STREAM_FIELDS = tuple(Stream.__dataclass_fields__)
"""The fields of :class:`Stream`, in the order of :meth:`Stream.rows`."""


def impact_speed(initial_velocity, chute_angle, chute: Chute, gravity=9.81):
    """Speed of the stream where it meets the chute, ``v_b = sqrt(v0^2 + 2 g (H0 + e/sin(alpha)))``
    (docs/model.md, "Trajectory": the stream falls freely from the valve to the chute, ``e/sin(alpha)`` below P).

    Parameters
    ----------
    initial_velocity : float or ndarray [m/s]
    chute_angle : float or ndarray [rad]
        Must be above 0: a vertical chute is never met.
    chute : Chute
    gravity : float [m/s^2]

    Returns
    -------
    float or ndarray [m/s]

    Examples
    --------
    >>> round(float(impact_speed(2.11965, np.radians(30), Chute())), 3)  # Table 4 (DEM): 10.79
    10.831
    """
    return _impact_speed(initial_velocity, np.sin(chute_angle), chute, gravity)


def _impact_speed(initial_velocity, sin_alpha, chute: Chute, gravity, xp=np):
    drop = chute.valve_height + chute.offset / (sin_alpha + 1e-300)  # e = 0 at 0 deg: the impact at P
    return xp.sqrt(initial_velocity * initial_velocity + 2.0 * gravity * drop)


def speed_after_impact(attenuation, chute_angle, impact_speed):
    """Speed along the chute just after impact, ``v1 = k cos(alpha) v_b`` (Eq. 1, with Eq. 8's ``k``)."""
    return attenuation * np.cos(chute_angle) * impact_speed


def tip_speed_squared(speed_after_impact, chute_angle, friction, effective_length,
                      rotation_speed, gravity=9.81, rotation="paper"):
    """Squared speed at the chute tip, Eq. (2).

    ``v2^2 = v1^2 + 2 g (cos(alpha) - mu sin(alpha)) l_beta + Omega^2 l_beta^2 f(alpha)``, with
    ``f`` from :data:`ROTATION_TERMS`. The paper writes ``4 pi^2 w^2`` with ``w`` in rev/s, which
    is ``Omega^2`` with ``Omega`` in rad/s.

    Parameters
    ----------
    speed_after_impact : float or ndarray [m/s]
    chute_angle : float or ndarray [rad]
    friction : float or ndarray [-]
    effective_length : float or ndarray [m]
    rotation_speed : float [rad/s]
    gravity : float [m/s^2]
    rotation : {"paper", "physical", "off"}

    Returns
    -------
    float or ndarray [m^2/s^2]
        Zero or negative where the stream stalls at the tip.
    """
    a, b = _speed_profile(np.sin(chute_angle), np.cos(chute_angle), friction, rotation_speed, gravity, rotation)
    return _tip_speed_squared(np.square(speed_after_impact), a, b, effective_length)


def stalls_on_chute(speed_after_impact, chute_angle, friction, effective_length,
                    rotation_speed, gravity=9.81, rotation="paper"):
    """True where ``v^2`` reaches zero anywhere on the chute, not only at the tip.

    Along the chute ``v^2(s) = v1^2 + 2 A s + B s^2`` (the integrand of Eq. 2), so the minimum
    over ``0 < s <= l_beta`` is at the tip or at ``s = -A/B``, where it is ``v1^2 - A^2/B``.
    """
    a, b = _speed_profile(np.sin(chute_angle), np.cos(chute_angle), friction, rotation_speed, gravity, rotation)
    return _stalls(np.square(speed_after_impact), a, b, effective_length)


def _speed_profile(sin_alpha, cos_alpha, friction, rotation_speed, gravity, rotation):
    """``A = g (cos - mu sin)`` and ``B = Omega^2 f(alpha)`` of ``v^2(s) = v1^2 + 2 A s + B s^2``."""
    term = ROTATION_TERMS.get(rotation) or choose(ROTATION_TERMS, rotation, "effects.chute_rotation")
    return gravity * (cos_alpha - friction * sin_alpha), rotation_speed**2 * term(sin_alpha, cos_alpha, friction)


def _tip_speed_squared(v1_squared, a, b, effective_length):
    """Eq. 2 as ``v1^2 + 2 A l_beta + B l_beta^2`` (floats or arrays)."""
    return v1_squared + 2.0 * a * effective_length + b * (effective_length * effective_length)


def _stalls(v1_squared, a, b, effective_length):
    at_tip = v1_squared + (2.0 * a + b * effective_length) * effective_length <= 0.0
    # An interior minimum needs B > 0 and 0 < -A/B < l_beta; there v^2 <= 0 is v1^2 B <= A^2.
    inside = (b > 0) & (a < 0) & (-a < b * effective_length) & (v1_squared * b <= a * a)
    return at_tip | inside


@dataclass(frozen=True)
class Trajectories:
    """The trajectory of each stream, one entry per chute angle.

    Where ``status`` is neither ``ok`` nor ``axis_fall`` the quantities after the failing
    step are NaN; the edges of the program turn them into nulls with the status beside them.

    Attributes
    ----------
    chute_angle : ndarray [rad]
    status_code : ndarray of int
        Index into :data:`STATUS_NAMES`.
    impact_speed : ndarray [m/s]
        ``v_b``.
    attenuation : ndarray [-]
        ``k``.
    attenuation_extrapolated : ndarray of bool
        ``k`` used outside its fitted angle range.
    speed_after_impact : ndarray [m/s]
        ``v1`` (Eq. 1).
    effective_length : ndarray [m]
        ``l_beta``.
    tip_speed : ndarray [m/s]
        ``v2`` (Eq. 2, or the integrated chute motion).
    launch : Launch
        Position and velocity at the chute tip (the stream's start when it misses the chute).
    fall_time : ndarray [s]
    falling_point : ndarray [m]
        Radius where the burden lands; the wall radius after a wall collision.
    free_falling_point : ndarray [m]
        Radius where the free trajectory meets the landing surface, ignoring the wall (Eq. 3).
    landing_depth : ndarray [m]
    wall_collision : ndarray of bool
    collision_depth : ndarray [m]
        Depth where the stream meets the wall; NaN without a collision.
    """

    chute_angle: np.ndarray
    status_code: np.ndarray
    impact_speed: np.ndarray
    attenuation: np.ndarray
    attenuation_extrapolated: np.ndarray
    speed_after_impact: np.ndarray
    effective_length: np.ndarray
    tip_speed: np.ndarray
    launch: Launch
    fall_time: np.ndarray
    falling_point: np.ndarray
    free_falling_point: np.ndarray
    landing_depth: np.ndarray
    wall_collision: np.ndarray
    collision_depth: np.ndarray

    @property
    def status(self) -> list[str]:
        """The status names, one per angle."""
        return [STATUS_NAMES[c] for c in np.atleast_1d(self.status_code)]

    @property
    def moving(self) -> np.ndarray:
        """True where the stream reaches the burden (``ok`` or ``axis_fall``)."""
        return np.isin(self.status_code, MOVING)


class Slide(NamedTuple):
    """The stream from the valve to the chute tip, before statuses are assigned (floats or arrays).

    ``stalled`` is None when it was not looked at (see :func:`chute_slide`).
    """

    alpha: np.ndarray
    sin_alpha: np.ndarray
    cos_alpha: np.ndarray
    contact: np.ndarray
    effective_length: np.ndarray
    impact_speed: np.ndarray
    attenuation: np.ndarray
    speed_after_impact: np.ndarray
    tip_speed_squared: np.ndarray
    stalled: np.ndarray
    tip_radius: np.ndarray
    tip_depth: np.ndarray
    omega: float

    def entry(self, i: int) -> Slide:
        """The slide of the ``i``-th stream alone."""
        return Slide(*(field[i] for field in self[:-1]), self.omega)


def chute_slide(furnace: Furnace, stream: Stream, chute_angle, effects: Effects, ode_rtol: float,
                checked: bool = True, xp=np) -> Slide:
    """Eqs. 1-2 for every stream: impact, attenuation and sliding to the tip.

    ``checked=False`` skips the range check of the angles and the stall test (``stalled`` is
    then None): for root searches inside a bracket already known to be valid. With
    ``xp=SCALAR_MATH`` the stream's fields and the angle are Python floats (no range check, and
    no ``coriolis``: its integrator is vectorised).
    """
    chute, g = furnace.chute, furnace.gravity
    alpha = chute_angle
    if xp is np:
        alpha = np.asarray(chute_angle, dtype=float) + 0.0 * stream.friction
        if checked and alpha.size and not (alpha.min() >= 0 and alpha.max() <= np.pi / 2):  # NaN fails both
            raise InvalidInput("chute_angle", "must lie in [0, 90] deg")
    omega = 0.0 if effects.chute_rotation == "off" else chute.rotation_speed
    sin_a, cos_a = xp.sin(alpha), xp.cos(alpha)
    l_beta, r_tip, z_tip = chute_geometry(chute, sin_a, cos_a)
    contact = l_beta > 0
    l_beta = xp.where(contact, l_beta, 0.0)
    v_b = _impact_speed(stream.initial_velocity, xp.where(contact, sin_a, _SIN_45), chute, g, xp)
    k = stream.attenuation(alpha)
    v1 = k * cos_a * v_b  # Eq. 1
    mu = stream.friction
    a, b = _speed_profile(sin_a, cos_a, mu, omega, g, effects.chute_rotation)
    v1_squared = v1 * v1
    if effects.coriolis:
        w_tip, stalled = chute_ode.tip_speed_squared(v1, alpha, mu, l_beta, omega, g,
                                                     ROTATION_TERMS[effects.chute_rotation], ode_rtol,
                                                     _stalls(v1_squared, a, b, l_beta))
    else:
        w_tip = _tip_speed_squared(v1_squared, a, b, l_beta)
        stalled = _stalls(v1_squared, a, b, l_beta) if checked else None
    return Slide(alpha, sin_a, cos_a, contact, l_beta, v_b, k, v1, w_tip, stalled, r_tip, z_tip, omega)


_SIN_45 = math.sqrt(0.5)
"""Stands in for ``sin(alpha)`` where the chute is missed, so that ``v_b`` stays finite."""


def tip_velocity(s: Slide, checked: bool = True, xp=np):
    """Radial, tangential and vertical speed [m/s] of the stream leaving the chute tip.

    ``v2 sin(alpha)``, ``Omega r_tip`` and ``v2 cos(alpha)`` with ``v2`` from Eq. 2; with
    ``checked`` NaN where ``k <= 0`` or the stream stalls on the chute.
    """
    w = s.tip_speed_squared
    if checked:
        w = xp.where(s.attenuation > 0, xp.where(s.stalled, math.nan, w), math.nan)
    v2 = xp.sqrt(w)
    return v2 * s.sin_alpha, s.omega * s.tip_radius, v2 * s.cos_alpha


def tip_launch(furnace: Furnace, stream: Stream, chute_angle, effects: Effects = Effects(), ode_rtol: float = 1e-8):
    """Where and how fast each stream leaves the chute tip (Eqs. 1-2), whatever the stock line.

    Parameters
    ----------
    furnace : Furnace
    stream : Stream
    chute_angle : float or ndarray [rad]
    effects : Effects
    ode_rtol : float [-]

    Returns
    -------
    tip_radius, tip_depth : ndarray [m]
    radial_speed, tangential_speed, vertical_speed : ndarray [m/s]
        NaN where ``k <= 0`` or the stream stalls on the chute.
    contact : ndarray of bool
        ``l_beta > 0``.

    The arguments of :func:`flat_landing` before the stock line, in its order.
    """
    s = chute_slide(furnace, stream, chute_angle, effects, ode_rtol)
    return (s.tip_radius, s.tip_depth, *tip_velocity(s), s.contact)


def flat_landing(tip_radius, tip_depth, radial_speed, tangential_speed, vertical_speed, contact,
                 stock_line, gravity=9.81, checked: bool = True, xp=np):
    """Flight time [s] and radius [m] where a flight from the chute tip meets a flat stock line
    (Eq. 3), ignoring the wall.

    Parameters
    ----------
    tip_radius, tip_depth : float or ndarray [m]
    radial_speed, tangential_speed, vertical_speed : float or ndarray [m/s]
        From :func:`tip_velocity`.
    contact : bool or ndarray of bool
        ``l_beta > 0``.
    stock_line : float or ndarray [m]
    gravity : float [m/s^2]
    checked : bool
        NaN where the tip is at or below the stock line, and a radius of zero where the chute is
        missed; without it the flight is taken as valid.
    xp : numpy or SCALAR_MATH
    """
    drop = stock_line - tip_depth
    if checked:
        drop = xp.where(drop > 0, drop, math.nan)
    time = fall_time(vertical_speed, drop, gravity, xp)
    radius = flight_radius(tip_radius, radial_speed, tangential_speed, time, xp)
    if checked:
        radius = xp.where(contact, radius, xp.where(xp.isnan(drop), math.nan, 0.0))
    return time, radius


def free_falling_point(furnace: Furnace, stream: Stream, chute_angle, stock_line,
                       effects: Effects = Effects(), ode_rtol: float = 1e-8, checked: bool = True, xp=np):
    """Radius [m] where the free trajectory meets a flat stock line (Eq. 3), ignoring the wall.

    The lean path of the correction's root search: NaN where the stream stalls on the chute, where
    ``k <= 0`` or where the tip is buried; zero where the chute is missed.

    Parameters
    ----------
    furnace : Furnace
    stream : Stream
    chute_angle : float or ndarray [rad]
    stock_line : float or ndarray [m]
    effects : Effects
    ode_rtol : float [-]
    checked : bool
        ``False`` for angles known to meet the chute, slide and fly (inside a bracket of valid
        angles): the statuses are then not looked at, which saves a third of the time.
    xp : numpy or burden.model.landing.SCALAR_MATH
        ``SCALAR_MATH`` for one stream entry of Python floats (:meth:`Stream.rows`) at one angle.
    """
    return flat_flight(furnace, chute_slide(furnace, stream, chute_angle, effects, ode_rtol, checked, xp), stock_line,
                       checked, xp)[-1]


def flat_flight(furnace: Furnace, s: Slide, stock_line, checked: bool = True, xp=np):
    """The flight of the streams of ``s`` (:func:`chute_slide`) to a flat stock line.

    Returns
    -------
    tuple
        The tip velocities of :func:`tip_velocity` [m/s], then the time [s] and the radius [m]
        of :func:`flat_landing`.
    """
    velocity = tip_velocity(s, checked, xp)
    return velocity + flat_landing(s.tip_radius, s.tip_depth, *velocity, s.contact, stock_line, furnace.gravity,
                                   checked, xp)


def solve_trajectories(furnace: Furnace, stream: Stream, chute_angle, landing,
                       effects: Effects = Effects(), ode_rtol: float = 1e-8) -> Trajectories:
    """Trajectories from the throttle valve to the landing, for each chute angle.

    Parameters
    ----------
    furnace : Furnace
    stream : Stream
        Broadcasts with ``chute_angle``.
    chute_angle : float or ndarray [rad]
        In [0, pi/2].
    landing : FlatStockLine or BurdenSurface
        Where the trajectory ends. A flat stock line's depth may be an array that broadcasts
        with the angles.
    effects : Effects
    ode_rtol : float [-]
        Relative tolerance of the integrated chute motion (``effects.coriolis`` only).

    Notes
    -----
    The hard regimes (docs/model.md, "Landing, wall and hard regimes": a status, never a crash)
    are statuses (:data:`STATUS_NAMES`), checked in that order: the tip buried under the surface,
    then ``k <= 0``, then a stall on the chute.
    """
    return trajectories_after(furnace, stream, chute_slide(furnace, stream, chute_angle, effects, ode_rtol), landing)


def trajectories_after(furnace: Furnace, stream: Stream, s: Slide, landing) -> Trajectories:
    """:func:`solve_trajectories` from the slide down the chute, worked out already (a checked
    :func:`chute_slide`): the statuses, the flight and the landing."""
    buried = landing.depth_at(s.tip_radius) <= s.tip_depth
    contact = s.contact
    status = _status(s, buried)
    moving = (status == OK) | (status == AXIS_FALL)
    v2 = np.where(contact & moving, np.sqrt(np.maximum(s.tip_speed_squared, 0.0)), np.nan)
    launch = _launch(furnace.chute, s, moving, v2, stream.initial_velocity)
    arrival = land(furnace, launch, landing)
    collided = moving & arrival.wall_collision

    def if_moving(x):
        return np.where(moving, x, np.nan)

    return Trajectories(
        chute_angle=s.alpha,
        status_code=status,
        impact_speed=np.where(contact, s.impact_speed, np.nan),
        attenuation=np.where(contact, s.attenuation, np.nan),
        attenuation_extrapolated=contact & stream.extrapolated(s.alpha),
        speed_after_impact=np.where(contact & ~buried, s.speed_after_impact, np.nan),
        effective_length=s.effective_length,
        tip_speed=v2,
        launch=launch,
        fall_time=if_moving(arrival.time),
        falling_point=if_moving(arrival.radius),
        free_falling_point=if_moving(arrival.free_radius),
        landing_depth=if_moving(arrival.depth),
        wall_collision=collided,
        collision_depth=np.where(collided, arrival.collision_depth, np.nan),
    )


def _status(s: Slide, buried):
    """The status codes (:data:`STATUS_NAMES`) in the order the hard regimes are checked."""
    return np.where(buried, TIP_BURIED,
                    np.where(~s.contact, AXIS_FALL,
                             np.where(s.attenuation <= 0, ATTENUATION_NONPOSITIVE,
                                      np.where(s.stalled, STALLED, OK))))


def status_on_stock_line(furnace: Furnace, stream: Stream, chute_angle, stock_line, effects: Effects = Effects(),
                         ode_rtol: float = 1e-8):
    """The status codes of :func:`solve_trajectories` on a flat stock line, without the flight.

    Parameters
    ----------
    furnace : Furnace
    stream : Stream
    chute_angle : float or ndarray [rad]
    stock_line : float or ndarray [m]
        Broadcasts with the angles.
    effects : Effects
    ode_rtol : float [-]
    """
    s = chute_slide(furnace, stream, chute_angle, effects, ode_rtol)
    return _status(s, stock_line <= s.tip_depth)


def lands_clear(furnace: Furnace, slides, flights, stock_line: float) -> bool:
    """Whether every stream of ``slides`` and ``flights`` (:func:`flat_trajectories`) slides off the
    chute, flies and lands inside the throat radius, so that it cannot touch the wall: the case
    where :func:`flat_trajectories` gives the trajectories of :func:`solve_trajectories`."""
    throat_radius = furnace.throat_radius
    return all(s.contact and s.attenuation > 0 and stock_line > s.tip_depth and flight[-1] < throat_radius
               and not s.stalled for s, flight in zip(slides, flights))


def flat_trajectories(furnace: Furnace, stream: Stream, slides, flights) -> Trajectories:
    """:func:`solve_trajectories` onto a flat stock line from work already done on Python floats,
    where every stream lands clear of the wall (:func:`lands_clear`).

    For a few streams numpy's cost per call outweighs its arithmetic, so the correction runs the
    same equations on Python floats and hands its last slides and flights here; elsewhere
    :func:`solve_trajectories` gives the statuses and the wall collisions.

    Parameters
    ----------
    furnace : Furnace
    stream : Stream
        One entry per slide.
    slides : sequence of Slide
        :func:`chute_slide` of each entry at its angle, checked, with ``xp=SCALAR_MATH`` (without
        ``coriolis``: its integrator is vectorised).
    flights : sequence of tuple
        :func:`flat_flight` of each slide to the stock line, unchecked.
    """
    s = Slide(*_columns(slides, len(Slide._fields)))
    radial, tangential, vertical, time, radius = _columns(flights, 5)
    n = radius.size
    return Trajectories(s.alpha, np.full(n, OK), s.impact_speed, s.attenuation, stream.extrapolated(s.alpha),
                        s.speed_after_impact, s.effective_length, np.sqrt(s.tip_speed_squared),
                        Launch(s.tip_radius, s.tip_depth, radial, tangential, vertical), time, radius, radius,
                        flight_depth(s.tip_depth, vertical, time, furnace.gravity), np.zeros(n, dtype=bool),
                        np.full(n, np.nan))


def _columns(rows, width: int):
    """Tuples of ``width`` floats (or bools) as one array per field, from one pass over them all
    (cheaper than numpy's array of the tuples, which looks at each item's type)."""
    return np.fromiter(chain.from_iterable(rows), float, len(rows) * width).reshape(len(rows), width).T


def _launch(chute: Chute, s: Slide, moving, v2, v0) -> Launch:
    """Start of free flight: the chute tip, or the throttle valve when the chute is missed."""
    flying = s.contact & moving
    speed = np.where(flying, v2, 0.0)
    return Launch(
        radius=np.where(s.contact, s.tip_radius, 0.0),
        depth=np.where(s.contact, s.tip_depth, chute.valve_depth),
        radial_speed=speed * s.sin_alpha,
        tangential_speed=np.where(flying, s.omega * s.tip_radius, 0.0),
        vertical_speed=np.where(flying, speed * s.cos_alpha, np.where(moving, v0, 0.0)),
    )


def trajectory_points(trajectories: Trajectories, chute: Chute, gravity=9.81, points: int = 40):
    """Points along each stream, for plots: the impact on the chute, then the flight from the tip.

    Returns
    -------
    radius, depth : ndarray [m], shape ``(n_angles, 1 + points)``
        NaN rows for streams that do not reach the burden. The flight ends at the wall collision
        or the landing.
    """
    alpha = np.atleast_1d(trajectories.chute_angle)
    launch = trajectories.launch
    contact = np.atleast_1d(trajectories.effective_length) > 0
    impact_depth = chute.suspension_depth + chute.offset / (np.sin(np.where(contact, alpha, np.pi / 4)) + 1e-300)
    start_depth = np.where(contact, impact_depth, np.atleast_1d(launch.depth))
    end = np.where(np.atleast_1d(trajectories.wall_collision), _collision_time(trajectories, gravity),
                   np.atleast_1d(trajectories.fall_time))
    t = np.linspace(0.0, 1.0, points)[None, :] * end[:, None]
    r, z = launch.expanded().position(t, gravity)
    radius = np.column_stack([np.zeros_like(alpha), r])
    depth = np.column_stack([start_depth, z])
    gone = ~np.atleast_1d(trajectories.moving)
    radius[gone] = np.nan
    depth[gone] = np.nan
    return radius, depth


def _collision_time(trajectories: Trajectories, gravity):
    launch = trajectories.launch
    return launch.time_to_depth(np.atleast_1d(trajectories.collision_depth), gravity)

"""Burden profile model: one triangular heap per chute revolution, volume conserved (Eq. 4; docs/profile.md, "Heaps").

The surface lives on a fixed grid of fractional radius ``rho = r/r_w(z)`` in [0, 1], stored as
the volume coordinate ``W = Furnace.volume_above(z)`` of the surface on each ray of constant
``rho``. The map ``(r, theta, z) -> (rho^2, theta, W)`` has the constant Jacobian ``1/(2 pi)``, so
the volume between two surfaces is exactly ``integral (W_1 - W_2) d(rho^2)``; the grid integrates
it with the trapezoidal rule in ``rho^2`` (:func:`grid_weights`). The same coordinates make the
uniform descent of :mod:`burden.model.descent` exact.

A heap has its apex over the falling point ``r_f`` at depth ``z_a`` and slopes down at
``phi_in`` toward the axis and ``phi_out`` toward the wall:
``z_heap(r) = z_a + tan(phi) |r - r_f|``. The new surface is the higher of the old one and the
heap (``f2 = max(f1, heap)`` in height, a minimum in depth), and ``z_a`` is found so that the
volume added equals the ring volume to a relative tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import InvalidInput, PhysicallyImpossible
from .furnace import Furnace

MAX_HEAP_ITERATIONS = 100
"""Iteration cap of the apex search; the safeguarded Newton steps need far fewer (see docs)."""
VOLUME_FLOOR = 1e-12
"""Absolute volume tolerance [m^3] below which the relative one cannot be met in floating point."""


@lru_cache(maxsize=16)
def grid_nodes(cells: int) -> np.ndarray:
    """``cells + 1`` equally spaced nodes of fractional radius ``rho`` [-], from the axis to the wall."""
    if not (isinstance(cells, (int, np.integer)) and 4 <= cells <= 4096):
        raise InvalidInput("numerics.grid_cells", f"must be an integer in [4, 4096], got {cells!r}")
    rho = np.linspace(0.0, 1.0, int(cells) + 1)
    rho.flags.writeable = False
    return rho


@lru_cache(maxsize=16)
def grid_weights(cells: int) -> np.ndarray:
    """Trapezoidal weights [-] in ``rho^2`` on :func:`grid_nodes`; they sum to 1.

    The volume between surfaces ``W_1 >= W_2`` is ``sum(weights * (W_1 - W_2))`` [m^3].
    """
    s = np.square(grid_nodes(cells))
    weights = np.zeros_like(s)
    weights[:-1] += 0.5 * np.diff(s)
    weights[1:] += 0.5 * np.diff(s)
    weights.flags.writeable = False
    return weights


def volume_between(lower, upper, cells: int):
    """Volume [m^3] between two surfaces given as volume coordinates ``W`` [m^3] on the grid."""
    return np.sum(grid_weights(cells) * (np.asarray(lower) - np.asarray(upper)), axis=-1)


def surface_radius(furnace: Furnace, rho, depth):
    """Physical radius ``r = rho r_w(z)`` [m] of grid points at ``depth`` [m]."""
    return np.asarray(rho) * furnace.wall_radius(depth)


def repose_slopes(furnace: Furnace, inner, outer):
    """``tan(phi_in)``, ``tan(phi_out)`` [-], refusing angles a heap in this furnace cannot have.

    Parameters
    ----------
    furnace : Furnace
    inner, outer : float [rad]
        ``phi_in`` and ``phi_out`` (docs/profile.md, "Heaps": ``phi_out = a + b alpha``, assumed).

    Notes
    -----
    Valid for ``0 < phi < min(90 deg, beta_s)``: a slope steeper than the stack wall would leave
    the heap surface unable to meet every ray of constant fractional radius once.
    """
    steepest = min(math.pi / 2, furnace.stack_angle)
    for name, angle in (("repose_inner", inner), ("repose_outer", outer)):
        if not 0 < angle < steepest:  # NaN fails too
            raise PhysicallyImpossible(name, f"{math.degrees(angle):.3g} deg: a repose angle must lie in "
                                             f"(0, {math.degrees(steepest):.3g}) deg (the stack angle)")
    return math.tan(inner), math.tan(outer)


@dataclass(frozen=True)
class HeapRays:
    """Where the heap surface of one ring meets each ray, as linear functions of the apex depth.

    On a ray of fractional radius ``rho`` the heap surface crosses at depth
    ``z* = (z_a + offset) * lift`` on one of three pieces: in the throat (``lift = 1``), or in the
    stack on the inner or the outer slope, where ``r = rho (R + (z - H_h)/tan(beta_s))`` makes
    the equation ``z = z_a + tan(phi)|r - r_f|`` linear in ``z`` with its own ``lift``.
    ``z*`` rises monotonically with ``z_a``, so exactly one piece holds it; ``lift = dz*/dz_a``.
    Each piece is kept as ``z* = z_a lift + base`` with ``base = offset lift``.
    """

    throat_base: np.ndarray
    inner_base: np.ndarray
    outer_base: np.ndarray
    inner_lift: np.ndarray
    outer_lift: np.ndarray
    throat_below: np.ndarray
    inner_rate: np.ndarray
    inner_limit: np.ndarray

    @classmethod
    def of(cls, furnace: Furnace, rho, falling_point: float, tan_inner: float, tan_outer: float) -> HeapRays:
        R, Hh, c = furnace.throat_radius, furnace.throat_height, furnace.wall_slope
        rho = np.asarray(rho, dtype=float)
        r_throat = rho * R
        inside = r_throat <= falling_point
        throat_offset = np.where(inside, tan_inner, -tan_outer) * (falling_point - r_throat)
        apex_line = falling_point - rho * (R - c * Hh)
        inner_divisor = 1.0 + (tan_inner * c) * rho
        inner_offset = tan_inner * apex_line
        inner_lift, outer_lift = 1.0 / inner_divisor, 1.0 / (1.0 - (tan_outer * c) * rho)
        # The throat piece holds while z* <= H_h. The inner stack piece holds while
        # rho r_w(z*) <= r_f, that is z_a rho c <= (r_f - rho (R - c H_h)) divisor - rho c offset;
        # never on rays already outside r_f where the stack begins.
        inner_rate = c * rho
        inner_limit = np.where(inside, apex_line * inner_divisor - inner_rate * inner_offset, -np.inf)
        return cls(throat_offset, inner_offset * inner_lift, (-tan_outer * apex_line) * outer_lift, inner_lift,
                   outer_lift, Hh - throat_offset, inner_rate, inner_limit)

    def depth(self, apex_depth: float):
        """Depth ``z*`` [m] of the heap surface on every ray, and ``dz*/dz_a`` [-]."""
        in_throat = apex_depth <= self.throat_below
        inner = apex_depth * self.inner_rate <= self.inner_limit
        lift = np.where(in_throat, 1.0, np.where(inner, self.inner_lift, self.outer_lift))
        base = np.where(in_throat, self.throat_base, np.where(inner, self.inner_base, self.outer_base))
        return apex_depth * lift + base, lift


def heap_depth(furnace: Furnace, rho, apex_depth: float, falling_point: float, inner, outer):
    """Depth [m] of a triangular heap's surface on rays of fractional radius ``rho`` (Sect. 2.1.2).

    Parameters
    ----------
    furnace : Furnace
    rho : ndarray [-]
        Fractional radii ``r/r_w(z)`` in [0, 1].
    apex_depth : float [m]
        ``z_a``, the depth of the apex over the falling point.
    falling_point : float [m]
        ``r_f``.
    inner, outer : float [rad]
        ``phi_in`` toward the axis, ``phi_out`` toward the wall.

    Returns
    -------
    ndarray [m]
        ``z*`` with ``z* = z_a + tan(phi) |rho r_w(z*) - r_f|``.
    """
    tan_inner, tan_outer = repose_slopes(furnace, inner, outer)
    return HeapRays.of(furnace, rho, falling_point, tan_inner, tan_outer).depth(apex_depth)[0]


@dataclass(frozen=True)
class Heap:
    """One ring laid on the surface.

    Attributes
    ----------
    volume_coordinate : ndarray [m^3]
        ``W`` of the new surface on the grid.
    depth : ndarray [m]
        Depth of the new surface on the grid.
    apex_depth : float [m]
    volume : float [m^3]
        The volume added, on the grid.
    residual : float [-]
        ``|volume - V_r| / V_r``.
    iterations : int
    """

    volume_coordinate: np.ndarray
    depth: np.ndarray
    apex_depth: float
    volume: float
    residual: float
    iterations: int


def lay_heap(furnace: Furnace, volume_coordinate, depth, ring_volume: float, falling_point: float,
             inner, outer, tolerance: float = 1e-6) -> Heap:
    """Lay one ring: the heap whose volume above the old surface is ``ring_volume`` (Eq. 4).

    Parameters
    ----------
    furnace : Furnace
    volume_coordinate : ndarray [m^3]
        ``W`` of the old surface on the grid of :func:`grid_nodes` (``cells + 1`` values).
    depth : ndarray [m]
        The old surface's depth, ``Furnace.depth_of_volume(volume_coordinate)``.
    ring_volume : float [m^3]
        ``V_r``.
    falling_point : float [m]
        ``r_f``; a falling point at or beyond the wall puts the whole heap on its inner slope.
    inner, outer : float [rad]
        ``phi_in`` and ``phi_out`` at this ring's chute angle.
    tolerance : float [-]
        ``eps`` of Eq. 4 relative to ``V_r`` (never below :data:`VOLUME_FLOOR` in absolute terms).

    Notes
    -----
    The added volume ``V(z_a) = sum w (W_old - W(z*))^+`` falls monotonically as the apex goes
    deeper, with the derivative ``-sum_covered w pi r_w(z*)^2 dz*/dz_a``. Newton steps on it are
    kept inside a bracket that starts at the deepest point of the old surface (no volume) and is
    extended upward until it holds the root; a step that leaves the bracket is a bisection.
    """
    W_old, z_old = np.asarray(volume_coordinate, dtype=float), np.asarray(depth, dtype=float)
    if not (0 < ring_volume < math.inf):  # NaN fails too
        raise InvalidInput("ring_volume", f"must be a positive finite volume, got {ring_volume!r}")
    if not 0 <= falling_point < math.inf:
        raise InvalidInput("falling_point", f"must be a finite radius >= 0, got {falling_point!r}")
    tan_inner, tan_outer = repose_slopes(furnace, inner, outer)
    cells = W_old.size - 1
    rho, weights = grid_nodes(cells), grid_weights(cells)
    rays = HeapRays.of(furnace, rho, falling_point, tan_inner, tan_outer)
    column = _column(furnace)
    allowed = max(tolerance * ring_volume, VOLUME_FLOOR)
    empty = float(z_old.max())
    deep, shallow = empty, -math.inf
    trial = _first_apex(furnace, rho, z_old, ring_volume, falling_point, tan_inner, tan_outer)
    for iteration in range(1, MAX_HEAP_ITERATIONS + 1):
        apex = trial
        z_heap, lift = rays.depth(apex)
        W_heap, area = column.volume_and_area(z_heap)
        gain = W_old - W_heap
        added = float(weights @ np.maximum(gain, 0.0))
        excess = added - ring_volume
        if abs(excess) <= allowed:
            break
        if excess > 0:
            shallow = apex
        else:
            deep = apex
        slope = -float((weights * (gain > 0)) @ (area * lift))
        trial = _next_apex(apex, excess, slope, shallow, deep, empty)
    return Heap(np.minimum(W_old, W_heap), np.minimum(z_old, z_heap), float(apex), added,
                abs(excess) / ring_volume, iteration)


@dataclass(frozen=True)
class _Column:
    """:meth:`Furnace.volume_above` and the cross-section ``pi r_w(z)^2`` [m^2] together, in one pass."""

    radius: float
    throat_height: float
    slope: float

    def volume_and_area(self, depth):
        """``W(z) = pi R^2 z + pi c b^2 (R + c b/3)`` with ``b = max(z - H_h, 0)``, and ``pi r_w(z)^2``."""
        R, Hh, c = self.radius, self.throat_height, self.slope
        below = np.maximum(depth - Hh, 0.0)
        wall = R + c * below
        volume = (np.pi * R * R) * depth + (np.pi * c) * (below * below) * (R + (c / 3.0) * below)
        return volume, np.pi * (wall * wall)


@lru_cache(maxsize=16)
def _column(furnace: Furnace) -> _Column:
    return _Column(furnace.throat_radius, furnace.throat_height, furnace.wall_slope)


def _first_apex(furnace, rho, z_old, volume, falling_point, tan_inner, tan_outer):
    """A guess of the apex depth: the old surface under the falling point, raised by the height
    of a heap of this volume on a flat floor (a ring by Pappus' rule, or a cone on the axis)."""
    radius = surface_radius(furnace, rho, z_old)
    floor = float(np.interp(falling_point, radius, z_old))
    spread = 1.0 / tan_inner + 1.0 / tan_outer
    ring_height = math.sqrt(volume / (math.pi * max(falling_point, 1e-9) * spread))
    cone_height = (3.0 * volume * tan_outer**2 / math.pi) ** (1.0 / 3.0)
    return floor - min(ring_height, cone_height)


def _next_apex(apex, excess, slope, shallow, deep, empty):
    """Newton step on ``V(z_a) - V_r``, kept inside ``(shallow, deep)``. While the shallow end
    is unknown, a step that leaves the bracket doubles the apex height above ``empty``, the
    deepest point of the old surface."""
    trial = apex - excess / slope if slope < 0 else -math.inf
    if shallow < trial < deep:
        return trial
    if math.isfinite(shallow):
        return 0.5 * (shallow + deep)
    return empty - 2.0 * max(empty - apex, 0.05)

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

from .errors import InvalidInput, PhysicallyImpossible, is_integer, shown
from .furnace import Furnace, column_volume

MAX_HEAP_ITERATIONS = 100
"""Iteration cap of the apex search; the safeguarded Newton steps need far fewer (see docs)."""
VOLUME_FLOOR = 1e-12
"""Absolute volume tolerance [m^3] below which the relative one cannot be met in floating point."""
GROUP_RAYS = 3000
"""Heaps times rays whose geometry :func:`lay_heaps` works out at once. Below it numpy's cost per
call bounds the time, so together is cheaper; above it the arrays outgrow the caches, and heap by
heap is (docs/speed.md, "Fourth round: the heap solver and the dump's charge")."""


@lru_cache(maxsize=16)
def grid_nodes(cells: int) -> np.ndarray:
    """``cells + 1`` equally spaced nodes of fractional radius ``rho`` [-], from the axis to the wall."""
    if not (is_integer(cells) and 4 <= cells <= 4096):
        raise InvalidInput("numerics.grid_cells", f"must be an integer in [4, 4096], got {shown(cells)}")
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
    return np.add.reduce(grid_weights(cells) * (np.asarray(lower) - np.asarray(upper)), axis=-1)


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
    """Where the heap surface of a ring meets each ray, as linear functions of the apex depth.

    On a ray of fractional radius ``rho`` the heap surface crosses at depth ``z* = z_a lift + base``
    on one of three pieces, in this order: the throat (``lift = 1``), and the inner and the outer
    slope in the stack, where ``r = rho (R + (z - H_h)/tan(beta_s))`` makes the equation
    ``z = z_a + tan(phi)|r - r_f|`` linear in ``z`` with its own ``lift``. ``z*`` rises
    monotonically with ``z_a``, so piece ``k`` holds for ``ends[k] < z_a <= ends[k + 1]``: the
    throat up to the apex depth where ``z* = H_h``, the inner slope up to where the apex itself
    lies on the ray (``rho r_w(z_a) = r_f``), the outer slope beyond. A piece that a ray never
    meets ends where the piece before it does.

    Attributes
    ----------
    lift, base : ndarray [-, m], shape ``(3, ..., rays)``
        ``...`` is empty for one heap and holds the heaps for several; the pieces come first, so
        that each is written whole.
    ends : ndarray [m], shape ``(4, ..., rays)``
        The first row ``-inf``, the last ``inf``.
    """

    lift: np.ndarray
    base: np.ndarray
    ends: np.ndarray

    @classmethod
    def of(cls, rays: _Rays, falling_point, tan_inner: float, tan_outer) -> HeapRays:
        """The heap of one ring on ``rays``, with ``falling_point`` [m] and ``tan_outer`` [-] floats,
        or of several, with arrays of shape ``(heaps, 1)``; all with the inner slope ``tan_inner``."""
        Hh = rays.column.throat_height
        inward = falling_point - rays.throat_radii
        heaps = inward.shape[:-1]
        lift_of, base_of = lift, base = np.empty((2, 3) + heaps + inward.shape[-1:])
        end_of = ends = np.empty((4,) + heaps + inward.shape[-1:])
        lift_of[0] = 1.0
        base_of[0] = _rise(inward, tan_inner, tan_outer)
        # In the stack the ray is r = rho (R - c H_h) + c rho z, so z = z_a + tan(phi_in) (r_f - r)
        # inside r_f and z = z_a - tan(phi_out) (r_f - r) outside are linear in z.
        apex_line = falling_point - rays.stack_radii
        np.divide(1.0, 1.0 + tan_inner * rays.widening, out=lift_of[1])
        np.divide(1.0, 1.0 - tan_outer * rays.widening, out=lift_of[2])
        np.multiply(tan_inner * apex_line, lift_of[1], out=base_of[1])
        np.multiply(-tan_outer * apex_line, lift_of[2], out=base_of[2])
        end_of[0] = -np.inf
        np.subtract(Hh, base_of[0], out=end_of[1])
        # The apex lies on the ray at H_h + (r_f - rho R)/(c rho); on the axis, or on a vertical
        # wall, a ray inside r_f never leaves the inner slope (+inf) and one outside never meets it.
        apex_on_ray = np.copysign(np.inf, inward)
        np.divide(inward, rays.widening, out=apex_on_ray, where=rays.widens)
        np.fmax(end_of[1], apex_on_ray + Hh, out=end_of[2])
        end_of[3] = np.inf
        return cls(lift, base, ends)

    def heap(self, index: int) -> HeapRays:
        """The rays of one of several heaps."""
        return HeapRays(self.lift[:, index], self.base[:, index], self.ends[:, index])

    def depth(self, apex_depth: float):
        """Depth ``z*`` [m] of one heap's surface on every ray.

        In the stack ``z - tan(phi)|r - r_f|`` is the lower of the two slopes' lines in ``z``, so
        ``z*`` is the deeper of their crossings.
        """
        crossing = apex_depth * self.lift + self.base
        return np.where(apex_depth <= self.ends[1], crossing[0], np.maximum(crossing[1], crossing[2]))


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
    return HeapRays.of(_Rays.of(furnace, rho), falling_point, tan_inner, tan_outer).depth(apex_depth)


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
    deeper, and it is a cubic in ``z_a`` between the rays' breakpoints (:class:`AddedVolume`).
    Newton steps on it are kept inside a bracket that starts at the deepest point of the old
    surface (no volume) and is extended upward until it holds the root; a step that leaves the
    bracket is a bisection.
    """
    _check_ring(ring_volume, falling_point)
    slopes = repose_slopes(furnace, inner, outer)
    surface = _Surface.of(furnace, volume_coordinate, depth)
    rays = _grid_rays(furnace, surface.cells)
    heap = HeapRays.of(rays, falling_point, *slopes)
    shares = AddedVolume.shares(heap, rays.column, grid_weights(surface.cells), surface.reaches_stack())
    return _lay(rays, heap, shares, surface, ring_volume, falling_point, slopes, tolerance)[0]


def lay_heaps(furnace: Furnace, volume_coordinate, depth, ring_volumes, falling_points, inner, outers,
              tolerance: float = 1e-6) -> list[Heap]:
    """Lay rings one after the other, each on the surface the one before it left (Eq. 4 for each).

    Ring by ring the same as :func:`lay_heap`, whose parameters these are, with one value per
    ring in ``ring_volumes`` [m^3], ``falling_points`` [m] and ``outers`` [rad]; ``inner`` [rad] is
    shared. The heaps' rays and the cubics of their shares are worked out together, for up to
    :data:`GROUP_RAYS` heaps times rays at once.
    """
    for ring_volume, falling_point in zip(ring_volumes, falling_points):
        _check_ring(ring_volume, falling_point)
    slopes = [repose_slopes(furnace, inner, outer) for outer in outers]
    surface = _Surface.of(furnace, volume_coordinate, depth)
    rays, weights = _grid_rays(furnace, surface.cells), grid_weights(surface.cells)
    group = max(1, GROUP_RAYS // (surface.cells + 1))
    laid = []
    for first in range(0, len(ring_volumes), group):
        part = slice(first, first + group)
        heaps = HeapRays.of(rays, np.array(falling_points[part], dtype=float)[:, None], slopes[0][0],
                            np.array([tan_outer for _, tan_outer in slopes[part]])[:, None])
        shares = AddedVolume.shares(heaps, rays.column, weights, surface.reaches_stack())
        for index, ring in enumerate(zip(ring_volumes[part], falling_points[part], slopes[part])):
            heap, surface = _lay(rays, heaps.heap(index), shares[:, :, index], surface, *ring, tolerance)
            laid.append(heap)
    return laid


def _check_ring(ring_volume, falling_point):
    if not (0 < ring_volume < math.inf):  # NaN fails too
        raise InvalidInput("ring_volume", f"must be a positive finite volume, got {shown(ring_volume)}")
    if not 0 <= falling_point < math.inf:
        raise InvalidInput("falling_point", f"must be a finite radius >= 0, got {shown(falling_point)}")


@dataclass(frozen=True)
class AddedVolume:
    """The added volume ``V(z_a)`` of Eq. 4 [m^3], a piecewise cubic in the apex depth.

    On each piece of each ray (:class:`HeapRays`) the heap's crossing is linear in ``z_a`` and
    ``W(z)`` is a cubic (:meth:`_Column.expansion`), so the ray's share ``w (W_old - W(z*))`` is a
    cubic in ``z_a``. It holds while the apex is on that piece and shallower than ``contact``,
    where the heap meets the old surface on that ray; deeper, the ray adds nothing. ``V`` is the
    sum of the cubics of the pieces the apex is on, one per ray at most. Each ray's own cubic is
    summed, not changes from piece to piece: those would cancel only to rounding, and the rest
    would grow with ``z_a^3``.

    Attributes
    ----------
    bounds : ndarray [m], shape ``(4, rays)``
        The pieces' ``ends``, none deeper than the ray's ``contact``.
    coefficients : ndarray, shape ``(4, 3 rays)``
        Of ``1, z_a, z_a^2, z_a^3`` [m^3, m^2, m, 1] in each piece's share, the pieces of
        :class:`HeapRays` one after the other.
    """

    bounds: np.ndarray
    coefficients: np.ndarray

    @staticmethod
    def shares(heaps: HeapRays, column: _Column, weights, stack: bool) -> np.ndarray:
        """The coefficients of ``-w W(z*)``, each piece's share without the old surface's ``w W_old``:
        shape ``(4, 3, ..., rays)``, the heaps of ``heaps``, if several, third. Without ``stack``
        the stack's pieces are left at zero: the surface lies nowhere below the throat's end, and
        heaps only raise it."""
        shares = np.zeros((4,) + heaps.lift.shape)
        column.expansion(heaps.lift, heaps.base, out=shares, stack=stack)
        shares *= -weights
        return shares

    @classmethod
    def on(cls, surface: _Surface, weights, heap: HeapRays, shares, contact) -> AddedVolume:
        """``V(z_a)`` of one heap on the old ``surface``: its :meth:`shares`, to which this adds the
        old surface's ``w W_old``, and the apex depth ``contact`` [m] at which it meets the old
        surface on each ray."""
        shares[0] += weights * surface.volume_coordinate
        return cls(np.minimum(heap.ends, contact), shares.reshape(4, -1))

    def at(self, apex_depth: float) -> tuple[float, float]:
        """``V`` [m^3] and ``dV/dz_a`` [m^2] at ``apex_depth`` [m]."""
        reached = self.bounds >= apex_depth
        c0, c1, c2, c3 = self.coefficients.dot((reached[1:] ^ reached[:-1]).ravel()).tolist()
        z = apex_depth
        return ((c3 * z + c2) * z + c1) * z + c0, (3.0 * c3 * z + 2.0 * c2) * z + c1


@dataclass(frozen=True)
class _Surface:
    """A surface on the grid, one row each: ``W`` [m^3], its depth [m], and how far it lies below
    the throat's end, ``max(z - H_h, 0)`` [m]."""

    rows: np.ndarray

    @classmethod
    def of(cls, furnace: Furnace, volume_coordinate, depth) -> _Surface:
        rows = np.empty((3, len(depth)))
        rows[0], rows[1] = volume_coordinate, depth
        np.maximum(rows[1] - furnace.throat_height, 0.0, out=rows[2])
        return cls(rows)

    @property
    def cells(self) -> int:
        return self.rows.shape[1] - 1

    @property
    def volume_coordinate(self) -> np.ndarray:
        return self.rows[0]

    @property
    def depth(self) -> np.ndarray:
        return self.rows[1]

    @property
    def below(self) -> np.ndarray:
        return self.rows[2]

    def reaches_stack(self) -> bool:
        return bool(np.logical_or.reduce(self.below))


def _lay(rays: _Rays, heap: HeapRays, shares, surface: _Surface, ring_volume: float, falling_point: float,
         slopes: tuple[float, float], tolerance: float) -> tuple[Heap, _Surface]:
    """The ``heap`` of one ring on ``surface`` (:func:`lay_heap`), and the surface it leaves.

    Newton steps on ``V`` kept inside ``(shallow, deep)``, from :func:`_first_apex` and a bracket
    starting at the old surface's deepest point, where ``V = 0``; each evaluates the cubic of
    :class:`AddedVolume`. Once that is within the tolerance, the new surface's volume on the grid,
    which equals it up to rounding, must be too; where rounding sets them apart by more (``|W|``
    far above ``V_r / eps``), the steps go on with the grid's volume.
    """
    tan_inner, tan_outer = slopes
    weights = grid_weights(surface.cells)
    radius = rays.radius(surface.below)
    contact = surface.depth - _rise(falling_point - radius, tan_inner, tan_outer)
    added = AddedVolume.on(surface, weights, heap, shares, contact)
    trial = _first_apex(radius, surface.depth, ring_volume, falling_point, tan_inner, tan_outer)
    allowed = max(tolerance * ring_volume, VOLUME_FLOOR)
    empty = float(np.maximum.reduce(surface.depth))
    deep, shallow = empty, -math.inf
    on_grid = False
    for iteration in range(1, MAX_HEAP_ITERATIONS + 1):  # noqa: B007 (the count is read after the loop)
        apex = trial
        volume, slope = added.at(apex)
        if on_grid or abs(volume - ring_volume) <= allowed:
            laid, volume = _covered(rays.column, weights, heap, surface, apex)
            on_grid = True
            if abs(volume - ring_volume) <= allowed:
                break
        excess = volume - ring_volume
        if excess > 0:
            shallow = apex
        else:
            deep = apex
        trial = _next_apex(apex, excess, slope, shallow, deep, empty)
    else:
        laid, volume = _covered(rays.column, weights, heap, surface, apex)
    return Heap(laid.volume_coordinate, laid.depth, apex, volume, abs(volume - ring_volume) / ring_volume,
                iteration), laid


def _covered(column: _Column, weights, heap: HeapRays, surface: _Surface, apex_depth: float):
    """``surface`` covered by ``heap`` with its apex at ``apex_depth`` [m], and the volume [m^3]
    between them on the grid."""
    rows = np.empty(surface.rows.shape)
    rows[1] = heap.depth(apex_depth)
    column.volume(rows[1], out=rows[::2])
    laid = np.minimum(surface.rows, rows, out=rows)
    return _Surface(laid), float(weights.dot(surface.volume_coordinate - laid[0]))


def _rise(inward, tan_inner, tan_outer):
    """Height [m] of a heap's surface above its apex at ``inward = r_f - r`` [m]: ``tan(phi)|r - r_f|``."""
    return np.maximum(tan_inner * inward, -tan_outer * inward)


@dataclass(frozen=True)
class _Column:
    """:meth:`Furnace.volume_above` as a cubic in the depth below the throat's end, piece by piece
    (:func:`burden.model.furnace.column_volume`, with ``k = 0`` in the throat and ``k = c`` in the
    stack)."""

    radius: float
    throat_height: float
    slope: float

    def volume(self, depth, out):
        """``W(z)`` [m^3] at ``depth`` [m] and ``max(z - H_h, 0)`` [m], into the two rows of ``out``."""
        below = np.maximum(depth - self.throat_height, 0.0, out=out[1])
        column_volume(self.radius, self.slope, depth, below, out=out[0])

    def expansion(self, lift, base, out, stack: bool):
        """The coefficients of ``W(z_a lift + base) = sum_k e_k z_a^k`` [m^3 m^-k] for the pieces
        of :class:`HeapRays` (``lift`` and ``base`` of shape ``(3, ...)``), each on its own cubic
        (the throat's continued below ``H_h``, the stack's above): the Taylor coefficients of ``W``
        at ``base``, written to ``out`` of shape ``(4, 3, ...)``, ``k`` first, which holds zeros; the
        stack's pieces only with ``stack``."""
        R, k = self.radius, self.slope
        np.multiply(np.pi * R * R, base[0], out=out[0, 0])
        out[1, 0] = np.pi * R * R
        if not stack:
            return
        stack_lift, stack_base = lift[1:], base[1:]
        below = stack_base - self.throat_height
        column_volume(R, k, stack_base, below, out=out[0, 1:])
        wall = R + k * below
        lifted = np.pi * stack_lift * wall  # pi L r_w
        widening = k * stack_lift  # d r_w / d z_a
        np.multiply(lifted, wall, out=out[1, 1:])
        np.multiply(lifted, widening, out=out[2, 1:])
        np.multiply((np.pi / 3.0) * widening, widening * stack_lift, out=out[3, 1:])


@dataclass(frozen=True)
class _Rays:
    """Rays of fractional radius ``rho`` [-] in a furnace: ``throat_radii = rho R`` [m] where they
    cross the throat, and in the stack ``r = rho r_w(z) = stack_radii + widening z`` with
    ``stack_radii = rho (R - c H_h)`` [m] and ``widening = c rho`` [-]."""

    column: _Column
    throat_radii: np.ndarray
    stack_radii: np.ndarray
    widening: np.ndarray
    widens: np.ndarray

    @classmethod
    def of(cls, furnace: Furnace, rho) -> _Rays:
        R, Hh, c = furnace.throat_radius, furnace.throat_height, furnace.wall_slope
        rho = np.asarray(rho, dtype=float)
        widening = c * rho
        return cls(_column(furnace), rho * R, rho * (R - c * Hh), widening, widening > 0)

    def radius(self, below):
        """``r = rho r_w(z)`` [m] on every ray, from the depth ``below`` [m] the throat's end."""
        return self.throat_radii + self.widening * below


@lru_cache(maxsize=16)
def _grid_rays(furnace: Furnace, cells: int) -> _Rays:
    return _Rays.of(furnace, grid_nodes(cells))


@lru_cache(maxsize=16)
def _column(furnace: Furnace) -> _Column:
    return _Column(furnace.throat_radius, furnace.throat_height, furnace.wall_slope)


def _first_apex(radius, z_old, volume, falling_point, tan_inner, tan_outer):
    """A guess of the apex depth: the old surface under the falling point (``radius`` [m] of its
    rays), raised by the height of a heap of this volume on a flat floor (a ring by Pappus'
    rule, or a cone on the axis)."""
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

"""Furnace and chute geometry (docs/model.md, "Coordinates and furnace geometry" and "Chute geometry").

Coordinates: ``z`` is the depth below the zero stock line [m], positive downwards; ``r`` is the
distance from the furnace axis [m]. The model is axisymmetric. Angles are in radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import InvalidInput, shown


@dataclass(frozen=True)
class Chute:
    """The rotating chute of a bell-less top.

    Parameters
    ----------
    length : float [m]
        ``l``, the chute length from the suspension point P.
    offset : float [m]
        ``e``, the distance from the chute's axis line to its working surface.
    tip_clearance : float [m]
        ``h2``, how far a vertical chute's tip hangs above the zero stock line.
    valve_height : float [m]
        ``H0``, the height of the throttle valve above P.
    rotation_speed : float [rad/s]
        ``Omega = 2 pi n``, the chute's angular speed about the furnace axis.
    """

    length: float = 2.6
    offset: float = 0.8
    tip_clearance: float = 0.25
    valve_height: float = 4.15
    rotation_speed: float = 2 * np.pi * 8 / 60

    def __post_init__(self):
        for name in ("length", "valve_height"):
            _require_positive(f"chute.{name}", getattr(self, name))
        for name in ("offset", "tip_clearance", "rotation_speed"):
            _require_non_negative(f"chute.{name}", getattr(self, name))

    @property
    def suspension_depth(self) -> float:
        """``z_P = -(l + h2)`` [m], the depth of the suspension point (negative: above zero)."""
        return -(self.length + self.tip_clearance)

    @property
    def valve_depth(self) -> float:
        """``z_P - H0`` [m], the depth of the throttle valve, whence a stream that misses the chute falls."""
        return self.suspension_depth - self.valve_height

    @property
    def contact_angle(self) -> float:
        """``atan(e/l)`` [rad]: below this chute angle the stream misses the chute
        (docs/model.md, "Chute geometry": it meets the chute e/sin(alpha) below P only where l_beta > 0)."""
        return float(np.arctan2(self.offset, self.length))


@dataclass(frozen=True)
class Feeder:
    """The throttle valve and feeding pipe above the chute.

    Parameters
    ----------
    throttle_opening : float [rad]
        ``gamma``, the opening of the throttle valve.
    pipe_diameter : float [m]
        ``d``, the diameter of the feeding pipe.
    """

    throttle_opening: float = np.radians(45.0)
    pipe_diameter: float = 0.6

    def __post_init__(self):
        _require_non_negative("feeder.throttle_opening", self.throttle_opening)
        _require_positive("feeder.pipe_diameter", self.pipe_diameter)


@dataclass(frozen=True)
class Furnace:
    """The furnace top: throat, upper stack, chute and feeder.

    Parameters
    ----------
    throat_radius : float [m]
        ``R = D0/2``.
    throat_height : float [m]
        ``H_h``, the depth at which the cylindrical throat ends and the stack widens: a furnace
        dimension, not the specified stock line (an operating setting of the furnace file).
    stack_angle : float [rad]
        ``beta_s``, the stack wall angle from the horizontal.
    stack_height : float [m]
        ``H_s``, the stack height below the throat.
    stock_rod_radius : float [m]
        The radius at which the stock rod reads the stock line (docs/profile.md, "Descent": the bed
        descends until its surface there is at the stock line).
    gravity : float [m/s^2]
    """

    throat_radius: float = 3.0
    throat_height: float = 1.7
    stack_angle: float = np.radians(83.0)
    stack_height: float = 12.6
    stock_rod_radius: float = 2.7
    gravity: float = 9.81
    chute: Chute = field(default_factory=Chute)
    feeder: Feeder = field(default_factory=Feeder)

    def __post_init__(self):
        for name in ("throat_radius", "stack_height", "gravity"):
            _require_positive(name, getattr(self, name))
        _require_non_negative("throat_height", self.throat_height)
        if not 0 < self.stack_angle <= np.pi / 2:
            raise InvalidInput("stack_angle", "must lie in (0, 90] deg from the horizontal")
        if not 0 <= self.stock_rod_radius < self.throat_radius:
            raise InvalidInput("stock_rod_radius", "must lie in [0, R) inside the throat")
        if self.chute.length >= self.throat_radius:
            raise InvalidInput("chute.length", "must be shorter than the throat radius")

    @property
    def bottom_depth(self) -> float:
        """``H_h + H_s`` [m], the deepest point the model describes."""
        return self.throat_height + self.stack_height

    @cached_property
    def wall_slope(self) -> float:
        """``dr_w/dz = 1/tan(beta_s)`` [-] of the stack wall."""
        return float(1.0 / np.tan(self.stack_angle))

    def wall_radius(self, depth):
        """Wall radius ``r_w(z)`` [m] at ``depth`` [m] (docs/model.md, "Coordinates and furnace geometry":
        a cylindrical throat on a conical stack).

        ``R`` down to the throat height (and above the zero stock line), then
        ``R + (z - H_h)/tan(beta_s)``.

        Examples
        --------
        >>> round(float(Furnace().wall_radius(2.7)), 6)  # 3 + 1/tan(83 deg)
        3.122785
        """
        below = (np.asarray(depth, dtype=float) if isinstance(depth, (list, tuple)) else depth) - self.throat_height
        # (x + |x|)/2 is max(x, 0) exactly, and costs no numpy call on a float (the correction's targets).
        return self.throat_radius + (below + abs(below)) * 0.5 * self.wall_slope

    def depth_of_wall_radius(self, radius):
        """Inverse of :meth:`wall_radius` for radii beyond the throat [m]."""
        beyond = np.maximum(np.asarray(radius, dtype=float) - self.throat_radius, 0.0)
        return self.throat_height + beyond / self.wall_slope

    def volume_above(self, depth):
        """Furnace volume ``W(z)`` [m^3] between the zero stock line and ``depth``.

        The volume coordinate of the descending model (docs/profile.md, "Descent": a uniform descent is
        ``W -> W + dV``). Above the zero stock line it
        continues the throat cylinder, so it is negative there.
        """
        z = np.asarray(depth, dtype=float)
        return column_volume(self.throat_radius, self.wall_slope, z, np.maximum(z - self.throat_height, 0.0))

    def depth_of_volume(self, volume):
        """Inverse of :meth:`volume_above`: the depth [m] with ``W(z) = volume``."""
        W = np.asarray(volume, dtype=float)
        R, Hh, c = self.throat_radius, self.throat_height, self.wall_slope
        W_throat = np.pi * R**2 * Hh
        in_throat = W / (np.pi * R**2)
        # Below the throat W - W_throat = pi/(3c) (r^3 - R^3) with the wall radius r = R + c x; x is
        # (r - R)/c = 3 (W - W_throat) / (pi (r^2 + r R + R^2)), which keeps its digits however small
        # c is (a vertical stack, c -> 0, is the throat's cylinder continued).
        excess = np.maximum(W - W_throat, 0.0)
        radius = np.cbrt(R**3 + (3.0 * c / np.pi) * excess)
        in_stack = Hh + (3.0 / np.pi) * excess / (radius * (radius + R) + R * R)
        return np.where(W <= W_throat, in_throat, in_stack)


def column_volume(radius, wall_slope, depth, below, out=None):
    """``W(z) = pi R^2 z + pi c b^2 (R + c b/3)`` [m^3] (:meth:`Furnace.volume_above`) at ``depth`` ``z`` [m],
    with ``below`` the depth ``b = max(z - H_h, 0)`` [m] below the throat's end, optionally into ``out``.

    The throat's cylinder continued to ``z``, and the stack's widening beyond it: its wall radius is
    ``R + c b`` with ``c = 1/tan(beta_s)``, so ``dW/dz = pi (R + c b)^2``.
    """
    over_square = (np.pi * wall_slope * radius) + (np.pi * wall_slope * wall_slope / 3.0) * below
    return np.add((np.pi * radius * radius) * depth, (below * below) * over_square, out=out)


def effective_length(chute: Chute, chute_angle):
    """Effective chute length ``l_beta = l - e/tan(alpha)`` [m] (docs/model.md, "Chute geometry": the
    stream meets the chute e/sin(alpha) below P).

    Parameters
    ----------
    chute : Chute
    chute_angle : float or ndarray [rad]
        ``alpha``, from the vertical.

    Returns
    -------
    float or ndarray [m]
        Zero or negative below :attr:`Chute.contact_angle`, where the stream misses the chute.

    Examples
    --------
    >>> round(float(effective_length(Chute(), np.radians(30))), 6)  # 2.6 - 0.8/tan(30 deg)
    1.214359
    """
    alpha = np.asarray(chute_angle, dtype=float)
    return chute_geometry(chute, np.sin(alpha), np.cos(alpha))[0]


def tip_position(chute: Chute, chute_angle):
    """Radius and depth of the chute tip ``(l_beta sin(alpha), z_P + l cos(alpha) + e sin(alpha))`` [m]."""
    alpha = np.asarray(chute_angle, dtype=float)
    return chute_geometry(chute, np.sin(alpha), np.cos(alpha))[1:]


def chute_geometry(chute: Chute, sin_alpha, cos_alpha):
    """``l_beta``, tip radius and tip depth [m] from the sine and cosine of the chute angle.

    Operators only, so that it serves Python floats and arrays alike. The tip radius is zero
    where ``l_beta <= 0`` (the stream misses the chute).

    Parameters
    ----------
    chute : Chute
    sin_alpha, cos_alpha : float or ndarray [-]
        Of the chute angle, in [0, 90] deg.
    """
    # Adding 1e-300 changes no sine above 1e-284 and keeps a vertical chute finite.
    l_beta = chute.length - chute.offset * cos_alpha / (sin_alpha + 1e-300)
    # (x + |x|)/2 is max(x, 0) exactly, for floats and arrays.
    radius = (l_beta + abs(l_beta)) * 0.5 * sin_alpha
    depth = chute.suspension_depth + chute.length * cos_alpha + chute.offset * sin_alpha
    return l_beta, radius, depth


def _require_positive(name: str, value: float):
    if not (np.isfinite(value) and value > 0):
        raise InvalidInput(name, f"must be a positive finite number, got {shown(value)}")


def _require_non_negative(name: str, value: float):
    if not (np.isfinite(value) and value >= 0):
        raise InvalidInput(name, f"must be a finite number >= 0, got {shown(value)}")

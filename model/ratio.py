"""Radial ore/coke ratio of a charge (the paper's Figs. 12d, 12f, 13b, 13d; docs/profile.md,
"Ore/coke ratio").

For one charge, its coke and its ore layer, the vertical thicknesses ``t_o(r)`` and ``t_c(r)``
are read at the radii of the charge's top surface. The ore fraction ``t_o/(t_o + t_c)`` is
bounded; the ratio ``t_o/t_c`` the paper plots is undefined (NaN, shown as null) where the coke
is thinner than a stated minimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .descent import BurdenBed, boundary_points
from .errors import InvalidInput
from .furnace import Furnace

NO_BURDEN = 1e-12
"""Total thickness [m] below which a radius holds no burden of the charge: its ore fraction is NaN."""


@dataclass(frozen=True)
class RatioProfile:
    """The radial ore/coke distribution of one charge.

    Attributes
    ----------
    radius : ndarray [m]
        ``r``, the radii of the charge's top surface nodes, from the axis to the wall.
    r_over_R : ndarray [-]
        ``r/R`` with ``R`` the throat radius, the axis of the paper's figures.
    fractional_radius : ndarray [-]
        ``r/r_w(z)`` on the top surface.
    ore_thickness, coke_thickness : ndarray [m]
        Vertical thicknesses ``t_o`` and ``t_c``.
    ore_fraction : ndarray [-]
        ``t_o/(t_o + t_c)`` in [0, 1]; NaN where neither layer is there.
    ore_to_coke : ndarray [-]
        ``t_o/t_c``; NaN where ``t_c < min_coke_thickness``.
    min_coke_thickness : float [m]
    ore_material, coke_material : str
    """

    radius: np.ndarray
    r_over_R: np.ndarray
    fractional_radius: np.ndarray
    ore_thickness: np.ndarray
    coke_thickness: np.ndarray
    ore_fraction: np.ndarray
    ore_to_coke: np.ndarray
    min_coke_thickness: float
    ore_material: str
    coke_material: str


def ore_fraction(ore_thickness, coke_thickness):
    """``t_o/(t_o + t_c)`` [-], bounded in [0, 1]; NaN where the total is below :data:`NO_BURDEN`.

    Parameters
    ----------
    ore_thickness, coke_thickness : float or ndarray [m]
        Non-negative.
    """
    total = np.asarray(ore_thickness, dtype=float) + np.asarray(coke_thickness, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > NO_BURDEN, np.clip(ore_thickness / total, 0.0, 1.0), np.nan)


def ore_to_coke(ore_thickness, coke_thickness, min_coke_thickness: float):
    """``t_o/t_c`` [-] (the paper's ratio of ore to coke); NaN where ``t_c < min_coke_thickness`` [m]."""
    coke = np.asarray(coke_thickness, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(coke >= min_coke_thickness, np.asarray(ore_thickness, dtype=float) / coke, np.nan)


def layer_thickness(furnace: Furnace, bed: BurdenBed, layer: int, radius):
    """Vertical thickness [m] of ``bed``'s layer ``layer`` (0 is the oldest) at ``radius`` [m]."""
    boundaries = bed.boundaries
    lower = boundary_points(furnace, bed.rho, boundaries[layer])
    upper = boundary_points(furnace, bed.rho, boundaries[layer + 1])
    return np.maximum(np.interp(radius, *lower) - np.interp(radius, *upper), 0.0)


def charge_ratio(furnace: Furnace, bed: BurdenBed, ore_layer: int, coke_layer: int,
                 min_coke_thickness: float) -> RatioProfile:
    """The ore/coke profile of the charge made of two layers of ``bed`` (vertical thicknesses, as the paper's
    layer plots show them).

    Parameters
    ----------
    furnace : Furnace
    bed : BurdenBed
    ore_layer, coke_layer : int
        Layer indices (negative counts from the top); the kinds must be ore and coke.
    min_coke_thickness : float [m]
    """
    n = len(bed.kinds)
    if not (-n <= ore_layer < n and -n <= coke_layer < n):
        raise InvalidInput("layers", f"the bed has {n} layers")
    ore_layer, coke_layer = ore_layer % n, coke_layer % n
    if bed.kinds[ore_layer] != "ore" or bed.kinds[coke_layer] != "coke":
        raise InvalidInput("layers", "a charge's ratio needs one ore and one coke layer of the bed")
    if not (np.isfinite(min_coke_thickness) and min_coke_thickness > 0):
        raise InvalidInput("numerics.min_coke_thickness", "must be a positive thickness")
    radius, _ = boundary_points(furnace, bed.rho, bed.boundaries[max(ore_layer, coke_layer) + 1])
    t_o = layer_thickness(furnace, bed, ore_layer, radius)
    t_c = layer_thickness(furnace, bed, coke_layer, radius)
    return RatioProfile(
        radius=radius,
        r_over_R=radius / furnace.throat_radius,
        fractional_radius=np.array(bed.rho),
        ore_thickness=t_o,
        coke_thickness=t_c,
        ore_fraction=ore_fraction(t_o, t_c),
        ore_to_coke=ore_to_coke(t_o, t_c, min_coke_thickness),
        min_coke_thickness=float(min_coke_thickness),
        ore_material=bed.materials[ore_layer],
        coke_material=bed.materials[coke_layer],
    )


def top_charge_ratio(furnace: Furnace, bed: BurdenBed, closing_kind: str,
                     min_coke_thickness: float) -> RatioProfile | None:
    """The ratio of the charge on top of ``bed``, or None when the top two layers are not one.

    A charge is on top when the top layer is of ``closing_kind`` (the kind charged last in a
    charge: ore when coke is charged first) and the layer beneath it is of the other kind.
    """
    kinds = bed.kinds
    if len(kinds) < 2 or kinds[-1] != closing_kind or kinds[-2] == closing_kind:
        return None
    ore, coke = (-1, -2) if closing_kind == "ore" else (-2, -1)
    return charge_ratio(furnace, bed, ore, coke, min_coke_thickness)

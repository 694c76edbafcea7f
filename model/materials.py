"""Burden materials: initial velocity (Eqs. 5-7), attenuation (Eqs. 8-11), blends (Sect. 3.4).

The regressions are kept in the units the paper fitted them in (degrees, millimetres) as data;
the functions take SI arguments and convert at the call.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import InvalidInput

LAYER_KINDS = ("ore", "coke")


@dataclass(frozen=True)
class InitialVelocityFit:
    """``v0 = intercept + per_opening*gamma[deg] + per_diameter*d[mm]`` [m/s] (Eqs. 5-7)."""

    intercept: float
    per_opening: float
    per_diameter: float


@dataclass(frozen=True)
class AttenuationFit:
    """``k = intercept + per_degree*alpha[deg]`` [-] (Eqs. 9-11), fitted on ``fit_range``."""

    intercept: float
    per_degree: float
    fit_range: tuple[float, float] = (np.radians(20.0), np.radians(45.0))


@dataclass(frozen=True)
class ReposeAngles:
    """Heap slopes: ``phi_in`` constant, ``phi_out = outer_intercept + outer_per_chute*alpha``
    (docs/profile.md, "Heaps": the paper gives no repose angles; the furnace file does).

    Parameters
    ----------
    inner : float [rad]
    outer_intercept : float [rad]
    outer_per_chute : float [-]
    """

    inner: float
    outer_intercept: float
    outer_per_chute: float

    def outer(self, chute_angle):
        """``phi_out`` [rad] for ``chute_angle`` [rad]."""
        return self.outer_intercept + self.outer_per_chute * np.asarray(chute_angle, dtype=float)


@dataclass(frozen=True)
class Material:
    """A burden material.

    Parameters
    ----------
    name : str
    kind : {"ore", "coke"}
        The layer the material forms, for the ore/coke ratio.
    friction : float [-]
        ``mu``, the friction coefficient on the chute.
    bulk_density : float [kg/m^3]
    initial_velocity : InitialVelocityFit
    attenuation : AttenuationFit
    repose : ReposeAngles
    """

    name: str
    kind: str
    friction: float
    bulk_density: float
    initial_velocity: InitialVelocityFit
    attenuation: AttenuationFit
    repose: ReposeAngles

    def __post_init__(self):
        if self.kind not in LAYER_KINDS:
            raise InvalidInput(f"materials.{self.name}.kind", f"must be one of {', '.join(LAYER_KINDS)}")
        if not (np.isfinite(self.friction) and 0 <= self.friction < 10):
            raise InvalidInput(f"materials.{self.name}.friction", "must lie in [0, 10)")
        if not (np.isfinite(self.bulk_density) and self.bulk_density > 0):
            raise InvalidInput(f"materials.{self.name}.bulk_density", "must be positive")
        repose = self.repose
        if not 0 < repose.inner < np.pi / 2:
            raise InvalidInput(f"materials.{self.name}.repose_inner", "must lie in (0, 90) deg")


def initial_velocity(material: Material, throttle_opening, pipe_diameter):
    """Initial velocity of the burden entering the feeding pipe, Eqs. (5)-(7).

    ``v0 = a + b*gamma + c*d`` with ``gamma`` in degrees and ``d`` in millimetres, the units the
    DEM regressions were fitted in (Chen et al., Sect. 3.1).

    Parameters
    ----------
    material : Material
    throttle_opening : float or ndarray [rad]
    pipe_diameter : float or ndarray [m]

    Returns
    -------
    float or ndarray [m/s]

    Notes
    -----
    The paper gives no range for its DEM runs (Fig. 6 is not reproduced in the text); the default
    45 deg and 600 mm give about 2.1-2.3 m/s.

    Examples
    --------
    >>> from burden.model import default_furnace
    >>> sinter = default_furnace().material("sinter")
    >>> round(float(initial_velocity(sinter, np.radians(45), 0.6)), 5)  # Eq. 6
    2.11965
    """
    fit = material.initial_velocity
    return (
        fit.intercept
        + fit.per_opening * np.degrees(throttle_opening)
        + fit.per_diameter * np.asarray(pipe_diameter, dtype=float) * 1000.0
    )


def attenuation_coefficient(material: Material, chute_angle):
    """Velocity attenuation ``k = v_c/v_b`` on impact (Eq. 8), linear in the chute angle (Eqs. 9-11).

    Parameters
    ----------
    material : Material
    chute_angle : float or ndarray [rad]

    Returns
    -------
    float or ndarray [-]

    Notes
    -----
    Fitted on 20-45 deg (Tables 3-5). Outside that range the value is an extrapolation; see
    :func:`is_extrapolated`.

    Examples
    --------
    >>> from burden.model import default_furnace
    >>> round(float(attenuation_coefficient(default_furnace().material("sinter"), np.radians(30))), 3)  # Eq. 10
    0.593
    """
    fit = material.attenuation
    return fit.intercept + fit.per_degree * np.degrees(chute_angle)


def is_extrapolated(material: Material, chute_angle):
    """True where ``chute_angle`` [rad] lies outside the attenuation fit's range."""
    return outside_fit(np.asarray(chute_angle, dtype=float), *material.attenuation.fit_range)


def outside_fit(chute_angle, low, high):
    """True where ``chute_angle`` [rad] lies outside ``[low, high]`` [rad], beyond rounding."""
    return (chute_angle < low - 1e-12) | (chute_angle > high + 1e-12)


def blend(
    name: str,
    parts: Mapping[Material, float],
    *,
    friction: float,
    bulk_density: float,
    repose: ReposeAngles,
) -> Material:
    """A mass-weighted blend of materials (Sect. 3.4: ore = sinter and pellet, lump ignored).

    The fits of ``k`` and ``v0`` are linear, so their weighted mean is again a linear fit; the
    weights are normalised over the parts given. The paper gives the blend the sinter friction,
    so ``friction`` is an argument, not a mean.
    """
    total = float(sum(parts.values()))
    if not parts or total <= 0 or any(w < 0 for w in parts.values()):
        raise InvalidInput(f"materials.{name}.blend", "needs non-negative weights with a positive sum")
    kinds = {m.kind for m in parts}
    if len(kinds) != 1:
        raise InvalidInput(f"materials.{name}.blend", "cannot mix ore and coke")
    weights = {m: w / total for m, w in parts.items()}

    def mean(get):
        return float(sum(w * get(m) for m, w in weights.items()))

    ranges = [m.attenuation.fit_range for m in parts]
    return Material(
        name=name,
        kind=kinds.pop(),
        friction=friction,
        bulk_density=bulk_density,
        initial_velocity=InitialVelocityFit(
            mean(lambda m: m.initial_velocity.intercept),
            mean(lambda m: m.initial_velocity.per_opening),
            mean(lambda m: m.initial_velocity.per_diameter),
        ),
        attenuation=AttenuationFit(
            mean(lambda m: m.attenuation.intercept),
            mean(lambda m: m.attenuation.per_degree),
            (max(r[0] for r in ranges), min(r[1] for r in ranges)),
        ),
        repose=repose,
    )

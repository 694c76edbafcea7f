"""The physical effects a scene may switch on or off, and the sub-models behind each name.

Each field of :class:`Effects` names a sub-model. Its valid names are the keys of one table here
(:data:`ATTENUATION_MODELS`, :data:`ROTATION_TERMS`, :data:`LANDINGS`), which the functions that
use the field dispatch through, and :class:`Effects` checks every field once, when it is made
(see :func:`burden.model.errors.choose`: a wrong name lists the valid ones). docs/model.md,
"Scenes: effects and outputs", says what each effect does and how to add one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import InvalidInput, choose, is_number
from .materials import Material

CONSTANT_K_RANGE = (0.0, 1.0)
"""``constant_k`` must lie in ``(low, high]`` [-]: a collision cannot add speed, nor stop it all."""


def _dem_linear(material: Material, effects: Effects):
    fit = material.attenuation
    return fit.intercept, fit.per_degree * 180.0 / math.pi, fit.fit_range


def _constant(material: Material, effects: Effects):
    return effects.constant_k, 0.0, (-math.inf, math.inf)


ATTENUATION_MODELS = {"dem_linear": _dem_linear, "constant": _constant}
"""Attenuation sub-models: each gives ``k = intercept + per_radian*alpha`` and its fit range [rad].

- ``dem_linear``: Eqs. 9-11, the DEM fits of Tables 3-5;
- ``constant``: ``k = constant_k`` (the paper's original model takes 0.8, Table 6).
"""

ROTATION_TERMS = {
    "paper": lambda sin_a, cos_a, mu: sin_a**2 - sin_a * cos_a,
    "physical": lambda sin_a, cos_a, mu: sin_a**2 + mu * sin_a * cos_a,
    "off": lambda sin_a, cos_a, mu: 0.0 * sin_a,
}
"""Angular factor ``f(alpha)`` of the rotation term ``C = Omega^2 l_beta^2 f(alpha)`` of Eq. 2.

``paper`` is Eq. 2 as printed (it reproduces Table 7); ``physical`` the rotating-frame
derivation (docs/model.md, "Errata"); ``off`` drops the rotation.
"""

LANDINGS = {"stock_line": "flat stock line at the measured depth (the paper, Sect. 2.1.1)",
            "surface": "first crossing with the current burden surface (beyond the paper)"}
"""Where a stream ends: the charge dispatches each name to its aim (:data:`burden.model.charging.AIMS`)."""


@dataclass(frozen=True)
class Effects:
    """Which sub-models the trajectory and landing use; checked when made.

    Parameters
    ----------
    initial_velocity : bool
        Use the DEM regressions for ``v0`` (Eqs. 5-7); ``False`` takes ``v0 = 0``.
    attenuation : {"dem_linear", "constant"}
        ``k(alpha)`` from Eqs. 9-11, or the constant ``constant_k``.
    constant_k : float [-]
        The attenuation used when ``attenuation == "constant"`` (the paper's original model: 0.8),
        in :data:`CONSTANT_K_RANGE`.
    chute_rotation : {"paper", "physical", "off"}
        The rotation term of Eq. 2; ``"off"`` also drops the tangential launch speed.
    coriolis : bool
        Integrate the chute motion numerically with the Coriolis side-wall friction.
    landing : {"stock_line", "surface"}
        Land on the flat stock line (the paper) or on the current burden surface.

    Raises
    ------
    InvalidInput, UnknownName
        Naming the field, as ``scene.effects.<field>``.
    """

    initial_velocity: bool = True
    attenuation: str = "dem_linear"
    constant_k: float = 0.8
    chute_rotation: str = "paper"
    coriolis: bool = False
    landing: str = "stock_line"

    def __post_init__(self):
        for name, table in (("attenuation", ATTENUATION_MODELS), ("chute_rotation", ROTATION_TERMS),
                            ("landing", LANDINGS)):
            choose(table, getattr(self, name), f"scene.effects.{name}")
        for name in ("initial_velocity", "coriolis"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidInput(f"scene.effects.{name}", "must be true or false")
        low, high = CONSTANT_K_RANGE
        k = self.constant_k
        if not (is_number(k) and low < k <= high):
            raise InvalidInput("scene.effects.constant_k", f"must lie in ({low:g}, {high:g}]")

"""The physical effects a scene may switch on or off (SPEC 11).

Each field names a sub-model; the functions that use a field dispatch it through a table whose
error lists the valid names (see :func:`burden.model.errors.choose`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Effects:
    """Which sub-models the trajectory and landing use.

    Parameters
    ----------
    initial_velocity : bool
        Use the DEM regressions for ``v0`` (Eqs. 5-7); ``False`` takes ``v0 = 0``.
    attenuation : {"dem_linear", "constant"}
        ``k(alpha)`` from Eqs. 9-11, or the constant ``constant_k``.
    constant_k : float [-]
        The attenuation used when ``attenuation == "constant"`` (the paper's original model: 0.8).
    chute_rotation : {"paper", "physical", "off"}
        The rotation term of Eq. 2 (SPEC 3); ``"off"`` also drops the tangential launch speed.
    coriolis : bool
        Integrate the chute motion numerically with the Coriolis side-wall friction.
    landing : {"stock_line", "surface"}
        Land on the flat stock line (the paper) or on the current burden surface.
    """

    initial_velocity: bool = True
    attenuation: str = "dem_linear"
    constant_k: float = 0.8
    chute_rotation: str = "paper"
    coriolis: bool = False
    landing: str = "stock_line"

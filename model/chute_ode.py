"""Chute motion integrated numerically, with Coriolis side-wall friction (docs/model.md, "Scenes: effects and
outputs": the ``coriolis`` effect, beyond the paper).

In the frame of the chute, rotating at ``Omega`` about the furnace axis, a particle sliding at
speed ``v`` down a chute inclined at ``alpha`` from the vertical moves radially at
``v sin(alpha)``. The Coriolis acceleration ``2 Omega v sin(alpha)`` presses it against the
chute's side wall, and the friction there adds ``-2 mu Omega v sin(alpha)`` along the chute:

    v dv/ds = g (cos(alpha) - mu sin(alpha)) + Omega^2 s f(alpha) - 2 mu Omega v sin(alpha)

where ``f`` is the rotation factor of Eq. 2. Without the last term this integrates to Eq. 2
exactly, which is how the integrator is checked. With ``w = v^2`` and ``s = sigma l_beta``
every stream is integrated over ``sigma`` in [0, 1] in one system.
"""

from __future__ import annotations

import numpy as np

CHECKPOINTS = 33
"""Points along the chute where a stall (``w <= 0``) is looked for."""
MIN_RTOL = 1e-13
"""The finest ``rtol`` asked of the integrator: scipy's ``solve_ivp`` raises anything below
``100 eps`` (2.2e-14) to that, with a warning, so a finer one would not be what it runs with."""


def tip_speed_squared(speed_after_impact, chute_angle, friction, effective_length,
                      rotation_speed, gravity, rotation_term, rtol=1e-8, stalls_anyway=False):
    """``v^2`` at the chute tip [m^2/s^2] with Coriolis side-wall friction, and a stall flag.

    Parameters
    ----------
    speed_after_impact : ndarray [m/s]
    chute_angle : ndarray [rad]
    friction : ndarray [-]
    effective_length : ndarray [m]
        Zero where the stream misses the chute.
    rotation_speed : float [rad/s]
    gravity : float [m/s^2]
    rotation_term : callable
        ``f(sin(alpha), cos(alpha), mu)`` of Eq. 2.
    rtol : float [-]
        Relative tolerance of the Runge-Kutta integration (``atol`` is ``rtol * 1e-3 m^2/s^2``).
    stalls_anyway : bool or ndarray of bool
        Where the stream stalls on the chute without the side-wall friction (Eq. 2's ``v^2``
        reaches zero: :func:`burden.model.trajectory.stalls_on_chute`). These are not integrated.

    Returns
    -------
    w_tip : ndarray [m^2/s^2]
        0 where ``stalls_anyway``.
    stalled : ndarray of bool
        Where ``w`` reaches zero on the chute: the stream stops there.

    Notes
    -----
    The side-wall term only takes speed off, so up to a stall ``w`` is nowhere above Eq. 2's: a
    stream that stalls without it stalls with it. Those streams are left out of the integration
    because a stall is a kink in ``w``, which makes the integrator's steps tiny for every stream of
    the system: on the correction's 1 deg grid, 25 of 73 angles stall without the side wall, and
    leaving them out takes the integration from about 7,900 to 1,000 evaluations of the system.
    """
    shape = np.shape(chute_angle)
    alpha, v1, mu, l_beta = (np.ravel(np.broadcast_to(x, shape)).astype(float)
                             for x in (chute_angle, speed_after_impact, friction, effective_length))
    stalled = np.ravel(np.broadcast_to(stalls_anyway, shape)).copy()
    w_tip = np.zeros(stalled.size)
    moving = ~stalled
    if moving.any():
        w_tip[moving], stalled[moving] = _integrated(alpha[moving], v1[moving], mu[moving], l_beta[moving],
                                                     rotation_speed, gravity, rotation_term, rtol)
    return w_tip.reshape(shape), stalled.reshape(shape)


def _integrated(alpha, v1, mu, l_beta, rotation_speed, gravity, rotation_term, rtol):
    """``w`` at the tip and the stall flags of :func:`tip_speed_squared`, integrated (1-d arrays)."""
    from scipy.integrate import solve_ivp  # about 1 s of import: only scenes with coriolis pay it

    sin_a, cos_a = np.sin(alpha), np.cos(alpha)
    slide = 2.0 * gravity * (cos_a - mu * sin_a)
    spin = 2.0 * rotation_speed**2 * rotation_term(sin_a, cos_a, mu)
    side = 4.0 * mu * rotation_speed * sin_a

    def rhs(sigma, w):
        rate = l_beta * (slide + spin * sigma * l_beta - side * np.sqrt(np.maximum(w, 0.0)))
        return np.where((w <= 0.0) & (rate < 0.0), 0.0, rate)

    solution = solve_ivp(rhs, (0.0, 1.0), np.square(v1), method="RK45", rtol=rtol,
                         atol=rtol * 1e-3, t_eval=np.linspace(0.0, 1.0, CHECKPOINTS))
    w = solution.y
    return w[:, -1], (w <= 0.0).any(axis=1) & (l_beta > 0)

"""Chute motion integrated numerically, with Coriolis side-wall friction (docs/model.md, "Scenes: effects and
outputs": the ``coriolis`` effect, beyond the paper).

In the frame of the chute, rotating at ``Omega`` about the furnace axis, a particle sliding at
speed ``v`` down a chute inclined at ``alpha`` from the vertical moves radially at
``v sin(alpha)``. The Coriolis acceleration ``2 Omega v sin(alpha)`` presses it against the
chute's side wall, and the friction there adds ``-2 mu Omega v sin(alpha)`` along the chute:

    v dv/ds = g (cos(alpha) - mu sin(alpha)) + Omega^2 s f(alpha) - 2 mu Omega v sin(alpha)

where ``f`` is the rotation factor of Eq. 2. Without the last term this integrates to Eq. 2
exactly, which is how the integrator is checked. The motion is integrated in time, as
``s'' = A + B s - C s'``, for every stream in one system: each stream leaves it at the tip
(``s = l_beta``) or where it stops (``s' = 0`` first).
"""

from __future__ import annotations

import numpy as np

MIN_RTOL = 1e-13
"""The finest ``rtol`` asked of the integrator: scipy's RK45 raises anything below ``100 eps``
(2.2e-14) to that, with a warning, so a finer one would not be what it runs with."""
LONGEST_SLIDE = 60.0
"""Time [s] after which a stream still on the chute counts as stalled: it is creeping towards a
point of rest short of the tip. Near the edge of a stall a stream slows almost to rest and the time
grows like a logarithm of its distance to the edge: over 0-90 deg in 0.05 deg steps, for both
materials and rotation terms, every stream had left or stopped within 18 s."""
_ROOT_STEP = 1e-14
"""Newton steps on a step's interpolant stop below this, as a fraction of the step."""
_ROOT_ITERATIONS = 100
"""More than the bisections that alone would bring the bracket below ``_ROOT_STEP`` (47)."""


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
        Relative tolerance of the Runge-Kutta integration (``atol`` is ``rtol * 1e-3`` m and m/s).
    stalls_anyway : bool or ndarray of bool
        Where the stream stalls on the chute without the side-wall friction (Eq. 2's ``v^2``
        reaches zero: :func:`burden.model.trajectory.stalls_on_chute`). These are not integrated.

    Returns
    -------
    w_tip : ndarray [m^2/s^2]
        0 where the stream stalls.
    stalled : ndarray of bool
        Where the speed reaches zero on the chute before the tip: the stream stops there.

    Notes
    -----
    The side-wall term only takes speed off, so up to a stall ``v`` is nowhere above Eq. 2's: a
    stream that stalls without it stalls with it, and is left out. In time the motion is smooth
    through a stop, where ``v^2`` over the chute length has a kink: integrated that way, a stream
    that stops between two output points and moves on was missed, and each stop made the
    integrator's steps tiny for every stream of the system (docs/model.md, "Coriolis side-wall
    friction").
    """
    shape = np.shape(chute_angle)
    alpha, v1, mu, l_beta = (np.ravel(np.broadcast_to(x, shape)).astype(float)
                             for x in (chute_angle, speed_after_impact, friction, effective_length))
    stalled = np.ravel(np.broadcast_to(stalls_anyway, shape)).copy()
    w_tip = np.where(l_beta > 0, 0.0, np.square(v1))
    sliding = ~stalled & (l_beta > 0)
    if sliding.any():
        w_tip[sliding], stalled[sliding] = _integrated(alpha[sliding], v1[sliding], mu[sliding], l_beta[sliding],
                                                       rotation_speed, gravity, rotation_term, rtol)
    return w_tip.reshape(shape), stalled.reshape(shape)


def _integrated(alpha, v1, mu, l_beta, rotation_speed, gravity, rotation_term, rtol):
    """``v^2`` at the tip and the stall flags of :func:`tip_speed_squared`, integrated (1-d arrays)."""
    from scipy.integrate import RK45  # about 1 s of import: only scenes with coriolis pay it

    sin_a, cos_a = np.sin(alpha), np.cos(alpha)
    motion = _Motion(gravity * (cos_a - mu * sin_a), rotation_speed**2 * rotation_term(sin_a, cos_a, mu),
                     2.0 * mu * rotation_speed * sin_a)
    n = alpha.size
    solver = RK45(motion.rates, 0.0, np.concatenate((np.zeros(n), v1)), LONGEST_SLIDE, rtol=rtol,
                  atol=rtol * 1e-3)
    stalled, sliding, reached = np.zeros(n, dtype=bool), np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    spans, ends = np.zeros(n), np.zeros((4, n))  # the step reaching the tip: its length, s and s' at both ends
    while sliding.any() and solver.status == "running":
        t0, y0 = solver.t, solver.y.copy()
        solver.step()
        s, v = solver.y[:n], solver.y[n:]
        tip = sliding & (s >= l_beta)
        spans[tip] = solver.t - t0
        ends[:, tip] = np.concatenate((y0, solver.y)).reshape(4, n)[:, tip]
        stop = sliding & ~tip & (v <= 0.0)
        reached |= tip
        stalled |= stop
        sliding &= ~(tip | stop)
    w_tip = np.zeros(n)
    w_tip[reached] = np.square(motion.speed_where(l_beta, spans, ends, reached))
    return w_tip, stalled | sliding


class _Motion:
    """``s'' = A + B s - C s'`` for every stream; the state is ``s`` [m] then ``s'`` [m/s]."""

    def __init__(self, a, b, c):
        self.a, self.b, self.c, self.n = a, b, c, a.size

    def rates(self, t, y):
        s, v = y[:self.n], y[self.n:]
        return np.concatenate((v, self.a + self.b * s - self.c * v))

    def speed_where(self, length, spans, ends, which):
        """``s'`` [m/s] where ``s`` reaches ``length`` within one step, for the streams ``which``:
        ``spans`` the step's length [s], ``ends`` ``s`` and ``s'`` at its start and at its end.

        On the quintic that matches ``s``, ``s'`` and ``s''`` at both ends of the step (its error
        is of higher order than the step's), by Newton's method kept inside the bracket.
        """
        h, (s0, v0, s1, v1) = spans[which], ends[:, which]
        a, b, c, length = self.a[which], self.b[which], self.c[which], length[which]
        p0, p1, p2 = s0, h * v0, 0.5 * h * h * (a + b * s0 - c * v0)
        d0 = s1 - (p0 + p1 + p2)
        d1 = h * v1 - (p1 + 2.0 * p2)
        d2 = h * h * (a + b * s1 - c * v1) - 2.0 * p2
        rising = (p0 - length, p1, p2, 10.0 * d0 - 4.0 * d1 + 0.5 * d2, -15.0 * d0 + 7.0 * d1 - d2,
                  6.0 * d0 - 3.0 * d1 + 0.5 * d2)
        x = _root_in_unit_interval(rising, (length - s0) / (s1 - s0))
        return _horner(_derivative(rising), x) / h


def _root_in_unit_interval(rising, guess):
    """The root in [0, 1] of each polynomial (coefficients in rising powers, arrays over the
    polynomials), negative at 0 and not at 1: Newton's method from ``guess``, bisecting where a
    step would leave the bracket."""
    slopes = _derivative(rising)
    x = np.clip(guess, 0.0, 1.0)
    low, high = np.zeros_like(x), np.ones_like(x)
    for _ in range(_ROOT_ITERATIONS):
        value = _horner(rising, x)
        low, high = np.where(value < 0.0, x, low), np.where(value < 0.0, high, x)
        newton = x - value / _horner(slopes, x)
        step = np.where((newton >= low) & (newton <= high), newton, 0.5 * (low + high)) - x
        x = x + step
        if np.all(np.abs(step) <= _ROOT_STEP):
            break
    return x


def _horner(rising, x):
    value = rising[-1]
    for coefficient in rising[-2::-1]:
        value = value * x + coefficient
    return value


def _derivative(rising):
    return tuple(power * coefficient for power, coefficient in enumerate(rising))[1:]

"""The chute motion with Coriolis side-wall friction (model/chute_ode.py; docs/model.md, "Coriolis
side-wall friction") against the exact solution of its linear ODE ``s'' = A + B s - C s'``.

The reference is the matrix exponential of ``d/dt (s, s', 1) = M (s, s', 1)``: stepped at 1 ms
to find where each stream reaches the tip or stops first, then solved for the tip with ``brentq``.
"""

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from burden.model.chute_ode import LONGEST_SLIDE, tip_speed_squared
from burden.model.effects import ROTATION_TERMS, Effects
from burden.model.trajectory import Stream, chute_slide
from tests.paper import CONFIG, FURNACE

REFERENCE_STEP = 1e-3
"""[s] After a stop the stream slides back for far longer than this, so no stop is stepped over."""
SIDE_WALL_STALLS = {("sinter", "paper"): 63.62, ("sinter", "physical"): 64.5045, ("coke", "physical"): 64.95}
"""[deg] Streams that stop part-way down the chute only through the side wall, and would move on
if they did not stop: the old integration in ``v^2`` over the chute length, looked at in 33 points,
let them through as ``ok``."""


def exact_tip_speeds(a, b, c, v1, length):
    """``s'`` at ``s = length`` for each stream, and where it stops first (``s' <= 0``) or never
    leaves the chute in ``LONGEST_SLIDE``."""
    motion = np.zeros((a.size, 3, 3))
    motion[:, 0, 1], motion[:, 1, 0], motion[:, 1, 1], motion[:, 1, 2] = 1.0, b, -c, a
    start = np.stack([np.zeros_like(v1), v1, np.ones_like(v1)], axis=1)
    step = expm(motion * REFERENCE_STEP)
    state, speed, stalled, sliding = start, np.full(a.size, np.nan), np.zeros(a.size, bool), np.ones(a.size, bool)
    for k in range(1, round(LONGEST_SLIDE / REFERENCE_STEP) + 1):
        state = np.einsum("nij,nj->ni", step, state)
        for i in np.flatnonzero(sliding & (state[:, 0] >= length)):
            speed[i], sliding[i] = speed_at_tip(motion[i], start[i], length[i], k * REFERENCE_STEP), False
        stop = sliding & (state[:, 1] <= 0.0)
        stalled |= stop
        sliding &= ~stop
        if not sliding.any():
            break
    return speed, stalled | sliding


def speed_at_tip(motion, start, length, passed):
    """``s'`` where ``s`` reaches ``length`` in the reference step that ends at ``passed`` [s]."""
    def state(t):
        return expm(motion * t) @ start

    t_tip = brentq(lambda t: state(t)[0] - length, passed - REFERENCE_STEP, passed, xtol=1e-15,
                   rtol=4 * np.finfo(float).eps)
    return state(t_tip)[1]


@pytest.mark.parametrize("material", ["sinter", "coke"])
@pytest.mark.parametrize("rotation", ["paper", "physical"])
def test_the_integrated_chute_motion_matches_the_exact_solution(material, rotation):
    effects = Effects(coriolis=True, chute_rotation=rotation)
    stream = Stream.of(CONFIG.material(material), FURNACE, effects)
    extra = [SIDE_WALL_STALLS.get((material, rotation), 64.0)]
    slide = chute_slide(FURNACE, stream, np.radians(np.r_[np.arange(20.0, 66.0, 0.5), extra]), effects, 1e-12)
    mu, omega, g = stream.friction, FURNACE.chute.rotation_speed, FURNACE.gravity
    a = g * (slide.cos_alpha - mu * slide.sin_alpha)
    b = omega**2 * ROTATION_TERMS[rotation](slide.sin_alpha, slide.cos_alpha, mu)
    speed, stalled = exact_tip_speeds(a, b, 2 * mu * omega * slide.sin_alpha, slide.speed_after_impact,
                                      slide.effective_length)
    assert slide.stalled.tolist() == stalled.tolist()
    assert 3 <= stalled.sum() < stalled.size - 60
    moving = ~stalled
    assert np.sqrt(slide.tip_speed_squared[moving]) == pytest.approx(speed[moving], rel=1e-10)
    assert (slide.tip_speed_squared[stalled] == 0).all()


@pytest.mark.parametrize("material, rotation", list(SIDE_WALL_STALLS))
def test_a_stream_that_stops_part_way_through_the_side_wall_alone_is_stalled(material, rotation):
    effects = Effects(coriolis=True, chute_rotation=rotation)
    stream = Stream.of(CONFIG.material(material), FURNACE, effects)
    angle = np.radians([SIDE_WALL_STALLS[material, rotation]])
    assert not chute_slide(FURNACE, stream, angle, Effects(chute_rotation=rotation), 1e-8).stalled[0]
    assert chute_slide(FURNACE, stream, angle, effects, 1e-8).stalled[0]


def test_a_stream_creeping_towards_a_point_of_rest_short_of_the_tip_is_stalled():
    """At 30 deg with mu = 0.5 and Omega = 3 rad/s: A = 1 m/s^2 (g = 1 / (cos 30 - sin 30 / 2)),
    C = 2 mu Omega sin 30 = 1.5 /s, and with ``f = -1/18``, B = -0.5 /s^2: overdamped (C^2 > -4 B)
    about the point of rest s = -A/B = 2 m, short of a 3 m chute. From s' = v1,
    s - 2 = (2 v1 - 4) exp(-t/2) + (2 - 2 v1) exp(-t).

    - v1 = 0.1 m/s: s - 2 = -3.8 exp(-t/2) + 1.8 exp(-t), and s' > 0 for ever: it creeps.
    - v1 = 10 m/s: s - 2 = 1 where u = exp(-t/2) = (16 + sqrt(184)) / 36 first, at s' = 18 u^2 - 8 u.
    """
    alpha = math.radians(30.0)
    gravity = 1.0 / (math.cos(alpha) - 0.5 * math.sin(alpha))
    w_tip, stalled = tip_speed_squared(np.array([0.1, 10.0]), np.full(2, alpha), np.full(2, 0.5), np.full(2, 3.0),
                                       3.0, gravity, lambda sin_a, cos_a, mu: np.full_like(sin_a, -1.0 / 18.0))
    u = (16.0 + math.sqrt(184.0)) / 36.0
    assert stalled.tolist() == [True, False]
    assert w_tip[0] == 0.0
    assert w_tip[1] == pytest.approx((18.0 * u * u - 8.0 * u) ** 2, rel=1e-7)

"""The trajectory equations (Eqs. 1-3; docs/model.md, "Trajectory") one by one, against hand-computed values.

The reference numbers come from evaluating each formula step by step in plain ``math`` for
sinter at 30 deg and a 2 m stock line with the default furnace (v0 = 2.11965 m/s, k = 0.593).
"""

import math

import numpy as np
import pytest

from burden.model import default_furnace
from burden.model.effects import Effects
from burden.model.errors import InvalidInput
from burden.model.furnace import Chute
from burden.model.landing import BurdenSurface, FlatStockLine, Launch
from burden.model.trajectory import (
    Stream,
    free_falling_point,
    impact_speed,
    solve_trajectories,
    speed_after_impact,
    stalls_on_chute,
    tip_speed_squared,
)

A30 = math.radians(30)
OMEGA = 0.8377580409572781  # 8 rpm
L_BETA_30 = 1.214359353944898
V_B_30 = 10.830877901744625
V1_30 = 5.562230537061617


@pytest.fixture(scope="module")
def config():
    return default_furnace()


@pytest.fixture(scope="module")
def sinter(config):
    return Stream.of(config.material("sinter"), config.furnace, Effects())


def test_impact_speed_sect_3():
    # v_b = sqrt(v0^2 + 2 g (H0 + e/sin(alpha))) = sqrt(2.11965^2 + 19.62 * 5.75)
    assert impact_speed(2.11965, A30, Chute()) == pytest.approx(V_B_30, rel=1e-12)


def test_speed_after_impact_eq_1():
    # v1 = k cos(alpha) v_b with k = v_c/v_b = 0.593 (Eq. 1; Eq. 8's k, from Eq. 10)
    assert speed_after_impact(0.593, A30, V_B_30) == pytest.approx(V1_30, rel=1e-12)


def test_tip_speed_eq_2_paper_rotation_term():
    # v2^2 = v1^2 + 2 g (cos - mu sin) l_beta + Omega^2 l_beta^2 (sin^2 - sin cos)
    w = tip_speed_squared(V1_30, A30, 0.52, L_BETA_30, OMEGA, 9.81, "paper")
    assert w == pytest.approx(45.18799215475958, rel=1e-12)


def test_tip_speed_eq_2_physical_rotation_term():
    # the rotating-frame form Omega^2 l_beta^2 (sin^2 + mu sin cos) (docs/model.md, "Errata")
    w = tip_speed_squared(V1_30, A30, 0.52, L_BETA_30, OMEGA, 9.81, "physical")
    assert w == pytest.approx(45.86919409894452, rel=1e-12)


def test_tip_speed_without_rotation_is_pure_sliding():
    w = tip_speed_squared(V1_30, A30, 0.52, L_BETA_30, OMEGA, 9.81, "off")
    assert w == pytest.approx(V1_30**2 + 2 * 9.81 * (math.cos(A30) - 0.52 * 0.5) * L_BETA_30, rel=1e-12)


def test_eq_3_fall_time_and_falling_point(config, sinter):
    # Y = v2 cos(alpha) t + g t^2/2 with Y = 2 - z_tip; L = sqrt((r_tip + v2 sin t)^2 + (Omega r_tip t)^2)
    t = solve_trajectories(config.furnace, sinter, A30, FlatStockLine(2.0))
    assert t.tip_speed == pytest.approx(6.7222014366396055, rel=1e-12)
    assert t.fall_time == pytest.approx(0.3011863503172526, rel=1e-10)
    assert t.falling_point == pytest.approx(1.6267277566967742, rel=1e-10)
    assert t.status == ["ok"]
    assert not t.wall_collision


def test_lean_falling_point_matches_the_full_solve(config, sinter):
    angles = np.radians(np.linspace(17.2, 63.0, 40))
    full = solve_trajectories(config.furnace, sinter, angles, FlatStockLine(3.0))
    assert free_falling_point(config.furnace, sinter, angles, 3.0) == pytest.approx(full.free_falling_point,
                                                                                    rel=1e-12)


def test_fall_time_keeps_precision_for_tiny_drops():
    launch = Launch(*(np.array([v]) for v in (0.5, 1.0, 1.0, 0.0, 8.0)))
    drop = 1e-9
    # t ~ Y / v_z for Y -> 0; the textbook root formula would lose most digits here
    assert launch.time_to_depth(1.0 + drop)[0] == pytest.approx(drop / 8.0, rel=1e-6)


def test_stall_is_found_inside_the_chute_not_only_at_the_tip():
    # v^2(s) = 1 - 4 s + 4 s^2 dips to 0 at s = 0.5 and is back to 1 at the tip (s = 1)
    a = math.radians(60)
    sin_a, cos_a = math.sin(a), math.cos(a)
    mu = 1.0
    omega = math.sqrt(4.0 / (sin_a**2 + mu * sin_a * cos_a))  # B = Omega^2 f = 4
    gravity = -2.0 / (cos_a - mu * sin_a)  # A = g (cos - mu sin) = -2 with g ~ 5.5 m/s^2
    assert gravity > 0
    assert tip_speed_squared(1.0, a, mu, 1.0, omega, gravity, "physical") == pytest.approx(1.0)
    assert stalls_on_chute(1.0, a, mu, 1.0, omega, gravity, "physical")


def test_coriolis_off_the_integrator_reproduces_eq_2(config):
    """With zero friction the side-wall term vanishes and the ODE must give Eq. 2 exactly."""
    effects = Effects(coriolis=True)
    frictionless = Stream.of(config.material("sinter"), config.furnace, effects)
    frictionless = Stream(frictionless.initial_velocity, np.float64(0.0), frictionless.k_intercept,
                          frictionless.k_per_radian, frictionless.fit_low, frictionless.fit_high)
    angles = np.radians([20.0, 30.0, 45.0, 60.0])
    integrated = solve_trajectories(config.furnace, frictionless, angles, FlatStockLine(2.0), effects,
                                    ode_rtol=1e-10)
    closed = solve_trajectories(config.furnace, frictionless, angles, FlatStockLine(2.0), Effects())
    assert integrated.tip_speed == pytest.approx(closed.tip_speed, rel=1e-7)


def test_coriolis_side_wall_friction_slows_the_stream(config):
    effects = Effects(coriolis=True)
    stream = Stream.of(config.material("sinter"), config.furnace, effects)
    angles = np.radians([25.0, 35.0, 45.0])
    with_side_wall = solve_trajectories(config.furnace, stream, angles, FlatStockLine(2.0), effects)
    closed = solve_trajectories(config.furnace, stream, angles, FlatStockLine(2.0), Effects())
    assert np.all(with_side_wall.tip_speed < closed.tip_speed)
    assert np.all(with_side_wall.falling_point < closed.falling_point)


def test_coriolis_integration_converges_with_the_tolerance(config):
    effects = Effects(coriolis=True)
    stream = Stream.of(config.material("sinter"), config.furnace, effects)
    angles = np.radians([30.0, 45.0])
    points = [solve_trajectories(config.furnace, stream, angles, FlatStockLine(2.0), effects,
                                 ode_rtol=tol).falling_point for tol in (1e-4, 1e-8, 1e-11)]
    assert np.max(np.abs(points[1] - points[2])) < 0.01 * np.max(np.abs(points[0] - points[2])) + 1e-9


def test_coriolis_leaves_streams_that_stall_without_the_side_wall_out_of_the_integration(config, monkeypatch):
    """The side-wall term only slows a stream (chute_ode.tip_speed_squared, Notes): what stalls by
    Eq. 2 stalls with it, and is not integrated."""
    import scipy.integrate

    integrated = []
    rk45 = scipy.integrate.RK45

    def recording(rates, t0, y0, t_bound, **options):
        integrated.append(len(y0) // 2)
        return rk45(rates, t0, y0, t_bound, **options)

    monkeypatch.setattr(scipy.integrate, "RK45", recording)
    effects = Effects(coriolis=True)
    stream = Stream.of(config.material("sinter"), config.furnace, effects)
    angles = np.radians([30.0, 45.0, 64.25, 66.0, 72.0])  # Eq. 2 stalls above 64.5-65 deg
    without = solve_trajectories(config.furnace, stream, angles, FlatStockLine(2.0), Effects())
    assert without.status == ["ok", "ok", "ok", "stalled", "stalled"]
    with_side_wall = solve_trajectories(config.furnace, stream, angles, FlatStockLine(2.0), effects)
    assert with_side_wall.status == ["ok", "ok", "stalled", "stalled", "stalled"]  # 64.25: the side wall's
    assert integrated == [3]
    assert np.isnan(with_side_wall.tip_speed[2:]).all()


def test_wall_collision_lands_the_burden_at_the_wall(config, sinter):
    t = solve_trajectories(config.furnace, sinter, math.radians(45), FlatStockLine(8.0))
    assert bool(t.wall_collision)
    assert 1.4 < t.collision_depth < 8.0
    assert t.falling_point == pytest.approx(config.furnace.wall_radius(8.0))
    assert t.free_falling_point > t.falling_point


@pytest.mark.parametrize("landing", [
    lambda: FlatStockLine(math.nan),
    lambda: FlatStockLine(np.array([2.0, math.inf])),
    lambda: BurdenSurface(np.array([0.0, 3.0]), np.array([2.0, math.nan])),
    lambda: BurdenSurface(np.array([0.0, math.nan]), np.array([2.0, 2.0])),
], ids=["flat-nan", "flat-inf", "surface-depth-nan", "surface-radius-nan"])
def test_a_landing_that_is_not_finite_is_refused(landing):
    """A NaN depth once gave a flight of no time: the tip's radius as the falling point, status ok."""
    with pytest.raises(InvalidInput, match="finite"):
        landing()


@pytest.mark.parametrize("effects", [Effects(), Effects(coriolis=True)], ids=["closed-form", "coriolis"])
def test_no_angles_give_no_trajectories(config, sinter, effects):
    landed = solve_trajectories(config.furnace, sinter, np.array([]), FlatStockLine(2.0), effects)
    assert landed.free_falling_point.shape == (0,) and landed.status == []
    assert free_falling_point(config.furnace, sinter, np.array([]), 2.0, effects).shape == (0,)


def test_a_stream_of_no_materials_is_refused(config):
    with pytest.raises(InvalidInput, match="at least one material"):
        Stream.of([], config.furnace, Effects())

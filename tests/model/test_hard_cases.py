"""The hard regimes (docs/model.md, "Landing, wall and hard regimes"): every answer is finite or carries an
explicit status, never a crash."""

import math
from dataclasses import replace

import numpy as np
import pytest

from burden.model import BurdenChain, Scene, default_furnace
from burden.model.charging import ChargingMatrix, Gear
from burden.model.effects import Effects
from burden.model.furnace import Chute
from burden.model.landing import FlatStockLine
from burden.model.trajectory import STATUS_NAMES, Stream, solve_trajectories

FIELDS = ("impact_speed", "attenuation", "speed_after_impact", "tip_speed", "fall_time", "falling_point",
          "free_falling_point", "landing_depth")
DOWNSTREAM_OF_SLIDING = ("tip_speed", "fall_time", "falling_point", "free_falling_point", "landing_depth")


def solve(angles_deg, stock_line, furnace=None, material="sinter", effects=Effects()):
    config = default_furnace()
    furnace = furnace or config.furnace
    stream = Stream.of(config.material(material), furnace, effects)
    return solve_trajectories(furnace, stream, np.radians(np.atleast_1d(angles_deg)),
                              FlatStockLine(stock_line), effects)


def assert_finite_or_status(t):
    """``ok`` rows are finite everywhere; other rows say why their later fields are missing."""
    for i, status in enumerate(t.status):
        assert status in STATUS_NAMES
        values = {f: np.atleast_1d(getattr(t, f))[i] for f in FIELDS}
        if status == "ok":
            assert all(np.isfinite(v) for v in values.values()), (status, values)
            assert values["falling_point"] >= 0
        elif status == "axis_fall":
            assert values["falling_point"] == 0.0 and np.isfinite(values["fall_time"])
        else:
            assert all(np.isnan(values[f]) for f in DOWNSTREAM_OF_SLIDING)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-6, 0.5, 10.0])
def test_vertical_and_near_vertical_chutes_miss_the_chute_and_fall_down_the_axis(angle):
    t = solve(angle, 2.0)
    assert t.status == ["axis_fall"]
    assert t.falling_point[0] == 0.0
    assert_finite_or_status(t)


def test_the_l_beta_sign_change_near_17_deg():
    contact = math.degrees(Chute().contact_angle)
    t = solve([contact - 1e-7, contact + 1e-7, contact + 0.01], 2.0)
    assert t.status == ["axis_fall", "ok", "ok"]
    # Just past the contact angle the stream is deflected at the tip: the falling point jumps.
    assert t.falling_point[0] == 0.0
    assert 0.5 < t.falling_point[1] < 0.7
    assert t.falling_point[2] == pytest.approx(t.falling_point[1], abs=0.01)
    assert_finite_or_status(t)


def test_high_angles_stall_on_the_chute():
    angles = np.arange(60.0, 90.01, 0.5)
    t = solve(angles, 2.0)
    assert_finite_or_status(t)
    status = np.array(t.status)
    assert set(status) <= {"ok", "stalled", "attenuation_nonpositive"}
    first_stall = angles[np.argmax(status != "ok")]
    assert 63.0 <= first_stall <= 66.0  # above about 64 deg with mu = 0.52
    assert np.all(status[angles >= first_stall] != "ok")


def test_k_never_goes_non_positive_silently():
    # k(alpha) = 0.968 - 0.0125 alpha reaches 0 at 77.4 deg (an extrapolation of Eq. 10)
    t = solve([77.0, 78.0, 90.0], 2.0)
    assert t.status[1:] == ["attenuation_nonpositive", "attenuation_nonpositive"]
    assert bool(t.attenuation_extrapolated[0])


def test_stock_line_above_the_chute_tip_buries_it():
    # at 20 deg the tip is at z = -0.133 m; a surface at -0.2 m is above it
    t = solve([20.0, 45.0], -0.2)
    assert t.status[0] == "tip_buried"
    assert_finite_or_status(t)


def test_a_chute_without_offset_at_0_deg_slides_down_from_its_suspension_point():
    # e = 0: the stream meets the chute at P (drop H0), and a vertical chute pours it onto the axis
    furnace = replace(default_furnace().furnace, chute=Chute(offset=0.0))
    t = solve([0.0, 30.0], 2.0, furnace)
    assert t.status == ["ok", "ok"] and t.falling_point[0] == 0.0
    v0 = float(np.atleast_1d(Stream.of(default_furnace().material("sinter"), furnace, Effects()).initial_velocity)[0])
    assert t.impact_speed[0] == pytest.approx(math.sqrt(v0**2 + 2 * furnace.gravity * furnace.chute.valve_height))
    assert_finite_or_status(t)


def test_a_gear_without_offset_at_0_deg_is_corrected_alike_alone_and_in_a_table():
    config = replace(default_furnace(), furnace=replace(default_furnace().furnace, chute=Chute(offset=0.0)))
    matrix = ChargingMatrix({"coke": (Gear(9, math.radians(30.0), 3), Gear(1, 0.0, 2)),
                             "ore": (Gear(9, math.radians(35.0), 3),)})
    chain = BurdenChain(config, Scene.build())
    for line in (1.4, 3.0):
        gears = chain.run(line, matrix=matrix).angles
        assert [g.status for g in gears] == ["ok"] * 3 and all(math.isfinite(g.residual) for g in gears)
    table = chain.correction_table([1.4, 3.0], matrix=matrix).corrections
    assert table.status == [["ok"] * 3] * 2


def test_the_stack_bottom_as_typed_is_a_stock_line():
    # H_h + H_s = 1.7 + 12.6 rounds to 14.299999999999999
    trajectories = BurdenChain(default_furnace()).trajectories("sinter", [30.0 * math.pi / 180], 14.3).trajectories
    assert trajectories.status == ["ok"]


def test_stock_line_deep_in_the_stack():
    angles = np.arange(0.0, 90.01, 2.5)
    t = solve(angles, 14.0)
    assert_finite_or_status(t)
    hit = t.wall_collision
    assert hit.any()
    assert np.all(t.falling_point[hit] == pytest.approx(default_furnace().furnace.wall_radius(14.0)))
    assert np.all((t.collision_depth[hit] > -1.0) & (t.collision_depth[hit] < 14.0))


@pytest.mark.parametrize("rpm", [0.0, 1e-9, 30.0, 120.0])
@pytest.mark.parametrize("rotation", ["paper", "physical", "off"])
def test_extreme_chute_speeds(rpm, rotation):
    config = default_furnace()
    furnace = replace(config.furnace, chute=replace(config.furnace.chute, rotation_speed=2 * math.pi * rpm / 60))
    t = solve(np.arange(0.0, 90.01, 5.0), 3.0, furnace, effects=Effects(chute_rotation=rotation))
    assert_finite_or_status(t)


@pytest.mark.parametrize("friction", [0.0, 1e-6, 0.9, 2.5])
def test_extreme_friction(friction):
    config = default_furnace()
    sinter = replace(config.material("sinter"), friction=friction)
    stream = Stream.of(sinter, config.furnace, Effects())
    t = solve_trajectories(config.furnace, stream, np.radians(np.arange(0.0, 90.01, 5.0)), FlatStockLine(3.0))
    assert_finite_or_status(t)
    if friction >= 0.9:
        assert "stalled" in t.status


def test_extreme_cases_with_the_integrated_chute_motion():
    effects = Effects(coriolis=True)
    t = solve(np.arange(0.0, 90.01, 5.0), 14.0, effects=effects)
    assert_finite_or_status(t)
    assert "stalled" in t.status


def test_out_of_range_angles_are_refused():
    with pytest.raises(ValueError, match="chute_angle"):
        solve([91.0], 2.0)
    with pytest.raises(ValueError, match="chute_angle"):
        solve([float("nan")], 2.0)

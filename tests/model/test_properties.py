"""Property tests over the whole valid input box (hypothesis)."""

import math

import numpy as np
from hypothesis import assume, given
from hypothesis import strategies as st

from burden.model.correction import RootSearch, correct_angles
from burden.model.effects import Effects
from burden.model.landing import FlatStockLine
from burden.model.trajectory import Stream, solve_trajectories
from tests.paper import CONFIG, FURNACE

TOP, BOTTOM = FURNACE.chute.suspension_depth, FURNACE.bottom_depth

materials = st.sampled_from(sorted(CONFIG.materials))
effects = st.builds(Effects, initial_velocity=st.booleans(), attenuation=st.sampled_from(["dem_linear", "constant"]),
                    constant_k=st.floats(0.05, 1.0), chute_rotation=st.sampled_from(["paper", "physical", "off"]))
angles = st.lists(st.floats(0.0, 90.0), min_size=1, max_size=8)
stock_lines = st.floats(TOP + 1e-6, BOTTOM)


@given(materials, effects, angles, stock_lines)
def test_falling_points_are_finite_and_non_negative_or_carry_a_status(material, effect, angles_deg, stock_line):
    stream = Stream.of(CONFIG.material(material), FURNACE, effect)
    t = solve_trajectories(FURNACE, stream, np.radians(angles_deg), FlatStockLine(stock_line), effect)
    moving = t.moving
    assert np.all(np.isfinite(t.falling_point[moving]))
    assert np.all(t.falling_point[moving] >= 0)
    assert np.all(t.falling_point[moving] <= FURNACE.wall_radius(stock_line) + 1e-9)
    assert np.all(np.isnan(t.falling_point[~moving]))
    assert np.all(np.isfinite(t.collision_depth[t.wall_collision]))


@given(st.sampled_from(["ore", "coke", "sinter", "pellet"]), st.lists(st.floats(20.0, 50.0), min_size=1, max_size=6),
       st.floats(0.5, 3.0))
def test_the_reference_stock_line_reproduces_the_nominal_angle(material, nominal_deg, reference):
    stream = Stream.of(CONFIG.material(material), FURNACE, Effects())
    nominal = np.radians(nominal_deg)
    c = correct_angles(FURNACE, stream, nominal, reference, reference)
    ok = np.array(c.status) == "ok"
    assume(ok.any())
    assert np.all(np.abs(c.corrected_angle[ok] - nominal[ok]) <= RootSearch().tolerance)


@given(st.sampled_from(["ore", "coke"]), st.floats(20.0, 45.0), st.floats(0.6, 10.0), st.floats(0.6, 10.0))
def test_corrected_angles_fall_as_the_stock_line_deepens(material, nominal_deg, h1, h2):
    assume(abs(h1 - h2) > 1e-3)
    shallow, deep = sorted((h1, h2))
    stream = Stream.of(CONFIG.material(material), FURNACE, Effects())
    nominal = np.radians([nominal_deg])
    a = correct_angles(FURNACE, stream, nominal, shallow, 1.4)
    b = correct_angles(FURNACE, stream, nominal, deep, 1.4)
    assume(a.status == ["ok"] and b.status == ["ok"])
    assert b.corrected_angle[0] < a.corrected_angle[0]


@given(st.sampled_from(["ore", "coke"]), st.floats(0.0, 90.0), stock_lines, st.floats(0.5, 5.0))
def test_the_correction_always_answers_with_a_status_and_finite_angles(material, nominal_deg, stock_line, reference):
    stream = Stream.of(CONFIG.material(material), FURNACE, Effects())
    c = correct_angles(FURNACE, stream, np.radians([nominal_deg]), stock_line, reference)
    if c.status[0] in ("ok", "unreachable", "nominal_past_peak", "axis_fall"):
        assert math.isfinite(c.corrected_angle[0])
        assert 0 <= c.corrected_angle[0] <= math.pi / 2
        assert math.isfinite(c.corrected.falling_point[0])
    else:
        assert math.isnan(c.corrected_angle[0])


tilt_limits = st.tuples(st.floats(0.0, 30.0), st.floats(30.0, 75.0))


@given(st.sampled_from(["ore", "coke"]), st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6), stock_lines,
       st.sampled_from(["eq12", "path_line"]), tilt_limits)
def test_every_target_centre_gear_and_tilt_limit_answers_with_a_status_and_no_nan(material, shares, stock_line,
                                                                                    target, tilt_deg):
    """Nominal angles anywhere in the tilt range (a chain refuses others), centre gears included."""
    stream = Stream.of(CONFIG.material(material), FURNACE, Effects())
    low, high = np.radians(tilt_deg)
    nominal_deg = [tilt_deg[0] + share * (tilt_deg[1] - tilt_deg[0]) for share in shares]
    c = correct_angles(FURNACE, stream, np.radians(nominal_deg), stock_line, 1.4, target=target, tilt_range=(low, high))
    for i, status in enumerate(c.status):
        if status in ("ok", "unreachable", "nominal_past_peak", "at_tilt_limit"):
            assert low <= c.corrected_angle[i] <= high
            assert math.isfinite(c.corrected.falling_point[i]) and math.isfinite(c.target_falling_point[i])
        elif status == "axis_fall":
            assert c.corrected_angle[i] == np.radians(nominal_deg[i])
            assert c.corrected.falling_point[i] == 0.0 and c.target_falling_point[i] == 0.0
        else:
            assert math.isnan(c.corrected_angle[i])
        assert (status == "at_tilt_limit") <= (c.corrected_angle[i] in (low, high))


@given(st.sampled_from(["ore", "coke"]), st.lists(st.floats(18.0, 50.0), min_size=1, max_size=6),
       st.sampled_from(["eq12", "path_line"]), st.floats(0.5, 3.0))
def test_both_searches_agree_for_every_target(material, nominal_deg, target, stock_line):
    from burden.model.correction import correct_angles_table

    stream = Stream.of(CONFIG.material(material), FURNACE, Effects())
    nominal = np.radians(nominal_deg)
    single = correct_angles(FURNACE, stream, nominal, stock_line, 1.4, target=target)
    table = correct_angles_table(FURNACE, stream, nominal, [stock_line], 1.4, target=target)
    assert single.status == table.status[0]
    np.testing.assert_allclose(single.corrected_angle, table.corrected_angle[0], rtol=0, atol=1e-12)

"""The chute-angle correction (Sect. 3.4, Eq. 12; SPEC 5)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from burden.model import default_furnace
from burden.model.correction import RootSearch, correct_angles, target_falling_point
from burden.model.effects import Effects
from burden.model.errors import InvalidInput, UnknownName
from burden.model.trajectory import Stream, free_falling_point

COT_83 = 0.1227845609029046


@pytest.fixture(scope="module")
def config():
    return default_furnace()


@pytest.fixture(scope="module")
def matrix(config):
    rows = config.matrix.rows()
    stream = Stream.of([config.material(m) for m, _ in rows], config.furnace, Effects())
    return stream, np.array([g.chute_angle for _, g in rows])


def test_eq_12_target_falling_point():
    # L' = L + H_d/tan(beta_s): 2.0 + 1.6 * cot(83 deg)
    assert target_falling_point(2.0, 3.0, 1.4, math.radians(83)) == pytest.approx(2.0 + 1.6 * COT_83, rel=1e-12)


def test_eq_12_with_a_stock_line_above_the_reference():
    assert target_falling_point(2.0, 1.0, 1.4, math.radians(83)) == pytest.approx(2.0 - 0.4 * COT_83, rel=1e-12)


def test_the_reference_stock_line_gives_back_the_nominal_angles(config, matrix):
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, 1.4, 1.4)
    assert c.corrected_angle == pytest.approx(nominal, abs=RootSearch().tolerance)
    assert c.status == ["ok"] * nominal.size


@pytest.mark.parametrize("stock_line", [0.5, 2.0, 3.0, 4.0, 8.0])
def test_corrected_falling_points_hit_the_eq_12_target(config, matrix, stock_line):
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, stock_line, 1.4)
    assert c.status == ["ok"] * nominal.size
    landed = free_falling_point(config.furnace, stream, c.corrected_angle, stock_line)
    assert landed == pytest.approx(c.target_falling_point, abs=1e-5)
    assert c.residual.max() < 1e-5
    assert c.converged


@pytest.mark.parametrize("stock_line", [3.0, 4.0])
def test_agrees_with_an_independent_brentq_on_each_gear(config, matrix, stock_line):
    """Cross-check against scipy's Brent solver, gear by gear, on the rising branch."""
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, stock_line, 1.4)
    for i, angle in enumerate(nominal):
        one = Stream(*(np.asarray(v)[i] for v in vars(stream).values()))
        reference = free_falling_point(config.furnace, one, angle, 1.4)
        target = reference + (stock_line - 1.4) * COT_83
        root = brentq(lambda a: free_falling_point(config.furnace, one, a, stock_line) - target,
                      math.radians(17.2), math.radians(55.0), xtol=1e-12)
        assert c.corrected_angle[i] == pytest.approx(root, abs=2e-6)


def test_deeper_stock_lines_give_smaller_angles(config, matrix):
    stream, nominal = matrix
    angles = [correct_angles(config.furnace, stream, nominal, h, 1.4).corrected_angle for h in (1.0, 1.4, 3.0, 4.0)]
    for shallower, deeper in zip(angles, angles[1:]):
        assert np.all(deeper < shallower)


def test_bisection_and_illinois_agree(config, matrix):
    stream, nominal = matrix
    illinois = correct_angles(config.furnace, stream, nominal, 3.0, 1.4)
    bisection = correct_angles(config.furnace, stream, nominal, 3.0, 1.4, search=RootSearch(method="bisection"))
    assert bisection.corrected_angle == pytest.approx(illinois.corrected_angle, abs=2 * RootSearch().tolerance)
    # bisection halves a 1 deg grid bracket down to 1e-4 deg: ceil(log2(1e4)) = 14 steps
    assert bisection.iterations == 14
    assert illinois.iterations < bisection.iterations


def test_an_iteration_cap_too_small_is_reported_as_not_converged(config, matrix):
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, 3.0, 1.4,
                       search=RootSearch(method="bisection", max_iterations=3))
    assert not c.converged
    assert c.iterations == 3
    assert np.all(np.isfinite(c.corrected_angle))
    assert c.residual.max() > 1e-4


def test_a_target_past_the_peak_is_unreachable_and_gets_the_peak_angle(config):
    sinter = Stream.of(config.material("sinter"), config.furnace, Effects())
    nominal = np.radians([56.0])
    c = correct_angles(config.furnace, sinter, nominal, 0.2, 1.4)
    assert c.status == ["unreachable"]
    angles = np.radians(np.linspace(40, 62, 2201))
    peak = angles[np.nanargmax(free_falling_point(config.furnace, sinter, angles, 0.2))]
    assert c.corrected_angle[0] == pytest.approx(peak, abs=math.radians(0.02))


def test_a_nominal_angle_past_the_peak_is_flagged(config):
    sinter = Stream.of(config.material("sinter"), config.furnace, Effects())
    c = correct_angles(config.furnace, sinter, np.radians([61.0]), 1.4, 1.4)
    assert c.status == ["nominal_past_peak"]
    assert c.corrected_angle[0] < math.radians(57.0)
    assert c.corrected.free_falling_point[0] == pytest.approx(c.reference_falling_point[0], abs=1e-5)


def test_a_stalling_nominal_angle_has_no_correction(config):
    sinter = Stream.of(config.material("sinter"), config.furnace, Effects())
    c = correct_angles(config.furnace, sinter, np.radians([40.0, 70.0]), 3.0, 1.4)
    assert c.status == ["ok", "stalled"]
    assert np.isnan(c.corrected_angle[1]) and np.isfinite(c.corrected_angle[0])


def test_a_buried_tip_at_the_measured_stock_line_is_a_status(config, matrix):
    # At -1 m the tip is buried for every angle below ~65 deg, and every angle above stalls.
    stream, nominal = matrix
    c = correct_angles(config.furnace, stream, nominal, -1.0, 1.4)
    assert set(c.status) == {"tip_buried"}
    assert np.all(np.isnan(c.corrected_angle))


@pytest.mark.parametrize("stock_line", [float("nan"), float("inf"), -3.0, 14.5])
def test_stock_lines_outside_the_furnace_are_refused(config, matrix, stock_line):
    stream, nominal = matrix
    with pytest.raises(InvalidInput) as caught:
        correct_angles(config.furnace, stream, nominal, stock_line, 1.4)
    assert caught.value.field == "stock_line"


def test_an_unknown_root_method_lists_the_valid_ones():
    with pytest.raises(UnknownName, match="bisection, illinois"):
        RootSearch(method="newton")

"""The bracket narrowing shared by the correction's root search and a flight's first crossing.

The hand-computed case is ``f(x) = x^2 - 2`` on ``[1, 2]``: regula falsi gives 4/3, then 7/5, both
below the root, so the Illinois rule halves ``f(2) = 2`` before the third trial,
``2 - 1 (2 - 7/5) / (1 + 1/25) = 37/26`` (plain regula falsi: 24/17).
"""

import math

import numpy as np
import pytest

from burden.model.brackets import bisection_step, illinois_step, narrow_brackets
from burden.model.landing import SCALAR_MATH, first_crossing


def square_minus_two(x):
    return x * x - 2.0


def never_done(lo, hi, f_lo, f_hi, f_trial):
    return np.ones(np.shape(lo), dtype=bool)


def narrowed(trials, step=illinois_step, **kwargs):
    one = np.array([1.0])
    return narrow_brackets(square_minus_two, one, 2 * one, -one, 2 * one, np.array([True]), step, never_done,
                           trials, **kwargs)


def test_the_illinois_rule_halves_the_end_kept_twice():
    assert narrowed(1).last == pytest.approx([4 / 3], rel=1e-15)
    assert narrowed(2).last == pytest.approx([7 / 5], rel=1e-15)
    third = narrowed(3)
    assert third.last == pytest.approx([37 / 26], rel=1e-15)
    # f(37/26) = 17/676 >= 0 replaces the upper end; the lower end stays at 7/5.
    assert third.hi == pytest.approx([37 / 26], rel=1e-15) and third.f_hi == pytest.approx([17 / 676], rel=1e-12)
    assert third.lo == pytest.approx([7 / 5], rel=1e-15) and third.f_lo == pytest.approx([-1 / 25], rel=1e-12)
    assert third.iterations.tolist() == [3] and third.active.tolist() == [True]


def test_illinois_converges_to_the_root_and_stops_where_told():
    def going(lo, hi, f_lo, f_hi, f_trial):
        return hi - lo > 1e-12

    one = np.array([1.0, 1.0])
    result = narrow_brackets(square_minus_two, one, 2 * one, -one, 2 * one, np.array([True, False]), illinois_step,
                             going, 100)
    assert result.hi[0] - result.lo[0] <= 1e-12
    assert result.lo[0] <= math.sqrt(2) <= result.hi[0]
    assert result.iterations[0] < 15 and not result.active[0]
    # The inactive row keeps its bracket and gets no trial.
    assert result.iterations[1] == 0 and result.lo[1] == 1.0 and result.hi[1] == 2.0 and result.last[1] == 2.0


def test_bisection_ignores_the_values():
    assert narrowed(3, step=bisection_step).last == pytest.approx([1.375], rel=1e-15)  # 1.5, 1.25, 1.375


def test_a_given_first_trial_replaces_the_step_once():
    result = narrowed(2, first=np.array([1.5]))
    assert result.hi == pytest.approx([1.5])  # f(1.5) = 0.25 >= 0
    assert result.last == pytest.approx([1.5 - 0.25 * 0.5 / 1.25], rel=1e-15)  # then regula falsi: 1.4


def test_a_nan_value_replaces_neither_end():
    def nan(x):
        return np.full(np.shape(x), np.nan)

    one = np.array([1.0])
    result = narrow_brackets(nan, one, 2 * one, -one, one, np.array([True]), illinois_step, never_done, 4)
    assert (result.lo, result.hi, result.f_lo, result.f_hi) == (1.0, 2.0, -1.0, 1.0)


def test_the_step_rules_on_floats_and_arrays_agree():
    assert illinois_step(1.0, 2.0, -1.0, 2.0, SCALAR_MATH) == illinois_step(np.array(1.0), 2.0, -1.0, 2.0)
    # A secant that cannot land inside the bracket (no sign change) falls back to the midpoint.
    with np.errstate(divide="ignore", invalid="ignore"):
        assert illinois_step(np.array([1.0]), 2.0, 1.0, 1.0) == 1.5


def test_first_crossing_of_a_line():
    """``t - 0.3 t_hi`` turns non-negative at 0.3 t_hi; regula falsi on a line needs one trial."""
    t_hi = np.array([1.0, 2.0])
    time, found = first_crossing(lambda t: t - 0.3 * (t_hi if np.ndim(t) == 1 else t_hi[:, None]), t_hi)
    assert found.tolist() == [True, True]
    assert time == pytest.approx(0.3 * t_hi, rel=1e-12)

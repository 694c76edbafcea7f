"""Sign-change brackets narrowed row by row: regula falsi with the Illinois rule, or bisection.

Two searches share this loop: the chute-angle correction's root search on the rising branch
(Sect. 3.4, Fig. 11; :mod:`burden.model.correction`), and the first crossing of a flight with the
wall or the burden surface (:mod:`burden.model.landing`). Each brings its function, its step rule
and its own test of when a row is done.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np


def illinois_step(lo, hi, f_lo, f_hi, xp=np):
    """The regula falsi trial in ``[lo, hi]`` from the end values ``f_lo < 0 <= f_hi``; the bracket's
    midpoint where the secant does not land strictly inside (floats with ``xp=SCALAR_MATH``, or arrays)."""
    trial = hi - f_hi * (hi - lo) / (f_hi - f_lo)
    # A NaN or infinite trial fails one of the comparisons too.
    return xp.where((trial > lo) & (trial < hi), trial, 0.5 * (lo + hi))


def bisection_step(lo, hi, f_lo, f_hi, xp=np):
    """The bracket's midpoint."""
    return 0.5 * (lo + hi)


class Brackets(NamedTuple):
    """Each row's bracket ``[lo, hi]`` with ``f_lo < 0 <= f_hi``, its last trial and how it ended."""

    lo: np.ndarray
    hi: np.ndarray
    f_lo: np.ndarray
    f_hi: np.ndarray
    last: np.ndarray
    """The last trial, ``hi`` for a row that had none."""
    f_last: np.ndarray
    iterations: np.ndarray
    """Trials made in each row (int)."""
    active: np.ndarray
    """Rows still going when the iteration cap stopped the loop."""


def narrow_brackets(f: Callable, lo, hi, f_lo, f_hi, active, step: Callable, going: Callable,
                    max_iterations: int, first=None) -> Brackets:
    """Narrow the bracket of every ``active`` row until ``going`` says it is done.

    Parameters
    ----------
    f : callable
        ``f(x)`` on an array shaped like ``lo``; its sign change is the root sought.
    lo, hi, f_lo, f_hi : ndarray
        The brackets and their end values, ``f_lo < 0 <= f_hi`` on the active rows.
    active : ndarray of bool
        The rows to narrow; the others keep their bracket and get no trial.
    step : callable
        ``step(lo, hi, f_lo, f_hi)``: a trial inside each bracket (:func:`illinois_step`,
        :func:`bisection_step`).
    going : callable
        ``going(lo, hi, f_lo, f_hi, f_trial)`` after each trial: True where a row goes on.
    max_iterations : int
        Trials per row at most.
    first : ndarray, optional
        The first trial of each row, instead of ``step``'s.

    Notes
    -----
    Illinois rule: when the same end of a bracket is replaced twice running, the value at the
    other end is halved, so that regula falsi does not keep one end for ever. Bisection ignores
    the values. A NaN ``f`` replaces neither end.
    """
    last, f_last = hi, f_hi
    last_side = np.zeros(np.shape(lo))
    iterations = np.zeros(np.shape(lo), dtype=int)
    for n in range(max_iterations):
        if not active.any():
            break
        with np.errstate(invalid="ignore", divide="ignore"):
            trial = np.where(active, first if n == 0 and first is not None else step(lo, hi, f_lo, f_hi), last)
        iterations += active
        f_trial = f(trial)
        left = active & (f_trial < 0)
        right = active & (f_trial >= 0)
        f_hi = np.where(left & (last_side < 0), 0.5 * f_hi, f_hi)
        f_lo = np.where(right & (last_side > 0), 0.5 * f_lo, f_lo)
        lo, f_lo = np.where(left, trial, lo), np.where(left, f_trial, f_lo)
        hi, f_hi = np.where(right, trial, hi), np.where(right, f_trial, f_hi)
        last_side = np.where(left, -1.0, np.where(right, 1.0, last_side))
        last, f_last = np.where(active, trial, last), np.where(active, f_trial, f_last)
        with np.errstate(invalid="ignore", divide="ignore"):
            active = active & going(lo, hi, f_lo, f_hi, f_trial)
    return Brackets(lo, hi, f_lo, f_hi, last, f_last, iterations, active)

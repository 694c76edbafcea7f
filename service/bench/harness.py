"""Timing harness: medians of repeated calls after a warm-up, with the spread, measured side by side.

Timings of settings that are compared are interleaved round by round, so that a machine that slows
down half-way (another job, thermal throttling) slows every setting alike instead of biasing the
ratio between them.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class Timing:
    """Seconds per call over repeated runs [s]."""

    median: float
    q1: float
    q3: float
    minimum: float
    runs: int

    @property
    def spread(self) -> float:
        """Interquartile range relative to the median [-]."""
        return (self.q3 - self.q1) / self.median if self.median > 0 else 0.0

    def describe(self) -> str:
        return f"{format_seconds(self.median)} (IQR {format_seconds(self.q1)}-{format_seconds(self.q3)}, n={self.runs})"


def format_seconds(seconds: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-9:.3g} ns"


def _timing(samples: list[float]) -> Timing:
    q1, _, q3 = statistics.quantiles(samples, n=4) if len(samples) > 1 else (samples[0],) * 3
    return Timing(statistics.median(samples), q1, q3, min(samples), len(samples))


def time_calls(functions: Mapping[str, Callable[[], object]], rounds: int = 15, warmup: int = 2,
               min_seconds: float = 0.02) -> dict[str, Timing]:
    """Time each function, interleaved: every round runs each one once (or a batch of calls, so
    that a round lasts at least ``min_seconds``). Returns seconds per call."""
    batch = {}
    for name, fn in functions.items():
        for _ in range(warmup):
            fn()
        started = time.perf_counter()
        fn()
        once = max(time.perf_counter() - started, 1e-9)
        batch[name] = max(1, int(min_seconds / once))
    samples: dict[str, list[float]] = {name: [] for name in functions}
    for _ in range(rounds):
        for name, fn in functions.items():
            n = batch[name]
            started = time.perf_counter()
            for _ in range(n):
                fn()
            samples[name].append((time.perf_counter() - started) / n)
    return {name: _timing(values) for name, values in samples.items()}

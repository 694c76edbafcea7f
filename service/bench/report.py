"""Tables and CSV files of benchmark points."""

from __future__ import annotations

import csv
import io

from .accuracy import Point
from .harness import format_seconds


def accuracy_table(points: list[Point]) -> str:
    lines = [f"{'knob':<18} {'setting':<44} {'error':>10} {'unit':<4} {'median':>9} {'IQR/median':>10}  error measured"]
    for p in points:
        error = "reference" if p.reference else f"{p.error:.3g}"
        lines.append(f"{p.knob:<18} {p.setting:<44} {error:>10} {p.unit:<4} {format_seconds(p.timing.median):>9} "
                     f"{p.timing.spread:>10.0%}  {p.error_name}")
    return "\n".join(lines)


def accuracy_csv(points: list[Point]) -> str:
    """The points as CSV, a row each."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["knob", "setting", "error_name", "error", "unit", "median_s", "q1_s", "q3_s", "runs", "reference"])
    for p in points:
        writer.writerow([p.knob, p.setting, p.error_name, repr(p.error), p.unit, repr(p.timing.median),
                         repr(p.timing.q1), repr(p.timing.q3), p.timing.runs, p.reference])
    return out.getvalue()

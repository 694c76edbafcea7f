"""Small SVG line charts for the operator page, laid out in Python and drawn by its templates.

No plotting library and no script: the page is rendered on the server from the dump log, and a
chart is a few ``<polyline>`` elements with their ticks. A chart's coordinates are in the SVG's
own units (``WIDTH`` by ``height``); the template draws them as they are.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

WIDTH = 640
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_TOP, MARGIN_BOTTOM = 52, 12, 10, 26
TICKS = 5
"""About this many ticks on a value axis."""
GEAR_COLOURS = 10
"""Gears get the CSS classes ``gear-0`` to ``gear-9`` (static/ui.css) in the order listed."""


@dataclass(frozen=True)
class Series:
    """One line of a chart through ``(index, value)`` points, in order; a ``None`` value breaks it."""

    label: str
    css: str
    points: Sequence[tuple[int, float | None]]
    markers: bool = False


@dataclass(frozen=True)
class Line:
    css: str
    points: str
    """``"x,y x,y ..."`` for a ``<polyline>``."""
    dots: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Chart:
    title: str
    height: int
    plot_box: tuple[float, float, float, float]
    """Left, top, width and height of the plotting area."""
    lines: tuple[Line, ...]
    y_ticks: tuple[tuple[float, str], ...]
    x_ticks: tuple[tuple[float, str], ...]
    legend: tuple[tuple[str, str], ...]
    """``(css, label)`` of each series, for the legend under the chart."""


def nice_ticks(low: float, high: float, count: int = TICKS) -> list[float]:
    """Round tick values covering ``[low, high]``: steps of 1, 2 or 5 times a power of ten."""
    if high - low < 1e-9:
        low, high = low - 0.5, high + 0.5
    raw = (high - low) / count
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    first = math.floor(low / step) * step
    return [round(first + i * step, 9) for i in range(math.ceil((high - first) / step) + 1)]


def _label(value: float) -> str:
    return f"{value + 0.0:g}"  # + 0.0: a tick at -0.0 reads 0


def line_chart(title: str, series: Sequence[Series], x_labels: Sequence[str], height: int = 200,
               downward: bool = False, label_every: int = 4) -> Chart:
    """A chart of ``series`` against the index of ``x_labels``, a label under every ``label_every``-th
    index counted back from the last.

    ``downward`` puts the axis's low values at the top (a depth such as the stock line).
    """
    left, top = MARGIN_LEFT, MARGIN_TOP
    width, inner = WIDTH - MARGIN_LEFT - MARGIN_RIGHT, height - MARGIN_TOP - MARGIN_BOTTOM
    known = [v for s in series for _, v in s.points if v is not None]
    ticks = nice_ticks(min(known), max(known)) if known else [0.0, 1.0]
    low, high = ticks[0], ticks[-1]
    count = max(len(x_labels), 1)

    def x(i: int) -> float:
        return round(left + width * (i + 0.5) / count, 1)

    def y(value: float) -> float:
        fraction = (value - low) / (high - low)
        return round(top + inner * (fraction if downward else 1.0 - fraction), 1)

    lines = []
    for s in series:
        for run in _runs([(x(i), y(v)) if v is not None else None for i, v in s.points]):
            lines.append(Line(s.css, " ".join(f"{px},{py}" for px, py in run), tuple(run) if s.markers else ()))
    return Chart(title, height, (left, top, width, inner), tuple(lines),
                 tuple((y(t), _label(t)) for t in ticks),
                 tuple((x(i), text) for i, text in enumerate(x_labels) if (count - 1 - i) % label_every == 0),
                 tuple((s.css, s.label) for s in series))


def _runs(points):
    """The unbroken runs of ``points`` (``None`` breaks a line)."""
    run = []
    for point in points:
        if point is None:
            if run:
                yield run
            run = []
        else:
            run.append(point)
    if run:
        yield run

"""Checks of drawn figures shared by the figure tests: overlapping labels, tick labels."""

from __future__ import annotations

from itertools import combinations

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text


def drawn(figure):
    """The figure drawn once (so that texts have their extents and ticks their labels)."""
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    return canvas.get_renderer()


def overlaps(texts, renderer) -> list[tuple[str, str]]:
    """The pairs of ``texts`` whose drawn boxes overlap (an annotation's text only, not its arrow)."""
    boxes = [(t.get_text(), Text.get_window_extent(t, renderer)) for t in texts]
    return [(a, b) for (a, box_a), (b, box_b) in combinations(boxes, 2) if box_a.overlaps(box_b)]


def tick_labels(figure) -> list[str]:
    """Every tick label of every axis of a drawn figure."""
    return [t.get_text() for ax in figure.axes for t in ax.get_xticklabels() + ax.get_yticklabels()]

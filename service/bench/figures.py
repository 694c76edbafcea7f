"""The accuracy-versus-time picture: error against time on log-log axes, one curve per knob."""

from __future__ import annotations

from collections import defaultdict

from matplotlib.figure import Figure

from .accuracy import Point


def accuracy_figure(points: list[Point]) -> Figure:
    """One panel per error unit (errors of different units are not comparable), one curve per
    knob, error and series; references (error 0 by definition) are left out."""
    curves: dict[tuple[str, str], list[Point]] = defaultdict(list)
    for p in points:
        if not p.reference and p.error > 0:
            curves[(p.unit, f"{p.knob}, {p.series or p.error_name}")].append(p)
    units = sorted({unit for unit, _ in curves})
    columns = 2 if len(units) > 1 else 1
    rows = -(-len(units) // columns)
    fig = Figure(figsize=(6.5 * columns, 4.8 * rows), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    for ax, unit in zip(axes, units):
        for (u, label), pts in sorted(curves.items()):
            if u != unit:
                continue
            pts = sorted(pts, key=lambda p: p.timing.median)
            ax.plot([p.timing.median * 1e3 for p in pts], [p.error for p in pts], marker="o", label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median time per call [ms]")
        ax.set_ylabel(f"error [{unit}]: {ERROR_NAMES.get(unit, '')}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    for ax in axes[len(units):]:
        ax.set_visible(False)
    fig.suptitle("burden: what accuracy costs in time")
    return fig


ERROR_NAMES = {
    "-": "RMS ore fraction",
    "%": "relative to DEM or to surface landing",
    "deg": "corrected angle",
    "m": "falling point",
}

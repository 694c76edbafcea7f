"""The accuracy-versus-time picture: error against time on log-log axes, one curve per knob."""

from __future__ import annotations

from collections import defaultdict

from matplotlib.figure import Figure

from .accuracy import Point


def accuracy_figure(points: list[Point]) -> Figure:
    """One panel per error unit (the errors of different knobs are not comparable otherwise),
    one curve per knob and error name; references (error 0 by definition) are left out."""
    curves: dict[tuple[str, str], list[Point]] = defaultdict(list)
    for p in points:
        if not p.reference and p.error > 0:
            curves[(p.unit, f"{p.knob}: {p.error_name}")].append(p)
    units = sorted({unit for unit, _ in curves})
    fig = Figure(figsize=(6.5 * max(len(units), 1), 5.0), layout="constrained")
    axes = fig.subplots(1, max(len(units), 1), squeeze=False)[0]
    for ax, unit in zip(axes, units):
        for (u, label), pts in sorted(curves.items()):
            if u != unit:
                continue
            pts = sorted(pts, key=lambda p: p.timing.median)
            ax.plot([p.timing.median * 1e3 for p in pts], [p.error for p in pts], marker="o", label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median time per call [ms]")
        ax.set_ylabel(f"error [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle("burden: what accuracy costs in time")
    return fig

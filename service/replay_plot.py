"""The figure of a replay: the stock line over time, and the corrected angle of every gear beneath it."""

from __future__ import annotations

from collections import defaultdict

from matplotlib.figure import Figure

from .plots import gear_colour, gear_hues, literal, spread
from .replay import Report

LINE_STYLES = {"coke": "--", "ore": "-"}
TRACE_LABEL_GAP = 0.018
"""Least distance between two trace names, as a fraction of the time axis."""


def replay_figure(report: Report) -> Figure:
    """Stock line [m] (depth, downwards) and corrected chute angles [deg] against replay time [h].

    Every gear line has its own colour: the gear's hue, dark for ore (solid) and light for coke
    (dashed). Traces follow each other on one time axis, separated by dotted lines and named in a
    band above, moved apart where they would overlap; rows that were refused or failed are marked
    along the bottom of the stock-line axis.
    """
    fig = Figure(figsize=(10, 7.6), layout="constrained")
    band, depth, angle = fig.subplots(3, 1, sharex=True, height_ratios=(0.32, 1, 2))
    timed = [o for o in report.outcomes if o.clock_s is not None]
    accepted = [o for o in timed if o.kind == "accepted"]
    depth.plot([o.clock_s / 3600 for o in accepted], [o.stock_line_m for o in accepted], ".-", lw=0.8, ms=3,
               label="accepted dump")
    refused = [o.clock_s / 3600 for o in timed if o.kind != "accepted"]
    if refused:
        # A rug, not points: a refused stock line (-1.5 m, NaN) would only stretch the axis.
        depth.vlines(refused, 0, 0.1, transform=depth.get_xaxis_transform(), color="crimson", lw=1,
                     label="refused or failed")
    depth.invert_yaxis()
    depth.set_ylabel("stock line [m]")
    depth.legend(fontsize="x-small", loc="center left", bbox_to_anchor=(1.0, 0.5))
    series = defaultdict(list)
    for o in accepted:
        for g in o.gears:
            series[(o.material, g["gear"])].append((o.clock_s / 3600, g["corrected_angle_deg"]))
    hues = gear_hues(gear for _, gear in series)
    for (material, gear), points in sorted(series.items(), key=lambda item: (item[0][0], -item[0][1])):
        hours, degrees = zip(*points)
        angle.plot(hours, degrees, LINE_STYLES.get(material, ":"), lw=1.2, label=f"{literal(material)} gear {gear}",
                   color=gear_colour(hues[gear], light=material != "ore"))
    angle.set_ylabel("corrected chute angle [deg]")
    angle.set_xlabel("replay time [h]")
    angle.legend(fontsize="x-small", loc="center left", bbox_to_anchor=(1.0, 0.5))
    _mark_traces(report, band, (depth, angle))
    return fig


def _mark_traces(report: Report, band, axes):
    """A dotted line where each trace starts, and its name in ``band``, apart from its neighbours."""
    starts = {}
    for o in report.outcomes:
        if o.clock_s is not None:
            starts.setdefault(o.trace, o.clock_s / 3600)
    for hour in starts.values():
        for ax in axes:
            ax.axvline(hour, color="grey", ls=":", lw=0.8)
    band.axis("off")
    if not starts:
        return
    low, high = axes[0].get_xlim()
    places = spread(list(starts.values()), TRACE_LABEL_GAP * (high - low), low, high)
    for (name, hour), place in zip(starts.items(), places):
        band.annotate(literal(name), (hour, 0.0), xycoords=("data", "axes fraction"), xytext=(place, 0.22),
                      textcoords=("data", "axes fraction"), rotation=90, ha="center", va="bottom",
                      fontsize="x-small", color="dimgrey",
                      arrowprops={"arrowstyle": "-", "color": "grey", "lw": 0.6})

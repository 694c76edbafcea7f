"""The figure of a replay: the stock line over time, and the corrected angle of every gear beneath it."""

from __future__ import annotations

from collections import defaultdict

from matplotlib.figure import Figure

from .replay import Report

LINE_STYLES = {"coke": "--", "ore": "-"}


def replay_figure(report: Report) -> Figure:
    """Stock line [m] (depth, downwards) and corrected chute angles [deg] against replay time [h].

    Traces follow each other on one time axis, separated by dotted lines; rows that were refused
    or failed are marked along the bottom of the stock-line axis.
    """
    fig = Figure(figsize=(10, 7), layout="constrained")
    depth, angle = fig.subplots(2, 1, sharex=True, height_ratios=(1, 2))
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
    for (material, gear), points in sorted(series.items()):
        hours, degrees = zip(*points)
        angle.plot(hours, degrees, LINE_STYLES.get(material, ":"), lw=1, label=f"{material} gear {gear}")
    angle.set_ylabel("corrected chute angle [deg]")
    angle.set_xlabel("replay time [h]")
    angle.legend(fontsize="x-small", loc="center left", bbox_to_anchor=(1.0, 0.5))
    _mark_traces(report, (depth, angle))
    return fig


def _mark_traces(report: Report, axes):
    starts = {}
    for o in report.outcomes:
        if o.clock_s is not None:
            starts.setdefault(o.trace, o.clock_s / 3600)
    for name, hour in starts.items():
        for ax in axes:
            ax.axvline(hour, color="grey", ls=":", lw=0.8)
        axes[0].annotate(name, (hour, 1), xycoords=("data", "axes fraction"), xytext=(2, -2), rotation=90,
                         textcoords="offset points", ha="left", va="top", fontsize="x-small", color="grey")

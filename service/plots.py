"""Figures of a charge for the CLI and the API: matplotlib ``Figure`` objects, never pyplot state.

:func:`charge_figure` draws what a process engineer compares with the paper's Figs. 12-13: on
the left the burden profile, the ore and coke layers in the throat and upper stack, the wall,
the stock line and the trajectories of the gears charged; on the right the radial ore fraction
and ore/coke ratio of the charge on top.
"""

from __future__ import annotations

import io

import numpy as np
from matplotlib.figure import Figure

from burden.model import BurdenChain, FurnaceConfig, Scene
from burden.model.descent import layer_structure
from burden.model.errors import InvalidInput

COLOURS = {"ore": "#b5562b", "coke": "#3b3b3b"}
SHADES = {"ore": ("#c9774f", "#e0a27f"), "coke": ("#5e5e5e", "#8c8c8c")}


def charge_figure(result, config: FurnaceConfig) -> Figure:
    """The burden profile with trajectories and layers, and the ore/coke ratio beside it.

    Parameters
    ----------
    result : burden.model.scene.ChainResult
        A run whose scene laid a charge (``profile``, ``ratio_profile`` or ``layers`` output);
        a single batch (one dump) is enough.
    config : FurnaceConfig
        The furnace the result was computed for.
    """
    if result.bed is None:
        raise InvalidInput("outputs", "the result holds no burden state: ask for profile, ratio_profile or layers")
    figure = Figure(figsize=(12.0, 5.5), layout="constrained")
    left, right = figure.subplots(1, 2, width_ratios=(1.6, 1.0))
    structure = result.layers or layer_structure(result.bed, config.furnace, config.memory_depth)
    _draw_layers(left, structure)
    _draw_furnace(left, config, result, structure)
    _draw_trajectories(left, config, result)
    _draw_ratio(right, result.ratio_profile)
    figure.suptitle(f"{config.name}: stock line {result.stock_line:g} m, "
                    f"reference {result.reference_stock_line:g} m")
    return figure


def png_bytes(figure: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG bytes."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def _draw_layers(ax, structure):
    drawn = set()
    for i, (kind, material) in enumerate(zip(structure.kinds, structure.materials)):
        lower_r, lower_z = structure.radius[i], structure.depth[i]
        upper_r, upper_z = structure.radius[i + 1], structure.depth[i + 1]
        label = material if material not in drawn else None
        drawn.add(material)
        ax.fill(np.concatenate([lower_r, upper_r[::-1]]), np.concatenate([lower_z, upper_z[::-1]]),
                color=SHADES[kind][i // 2 % 2], edgecolor=COLOURS[kind], linewidth=0.6, label=label)
    ax.plot(structure.radius[-1], structure.depth[-1], color="black", linewidth=1.2, label="burden surface")


def _draw_furnace(ax, config, result, structure):
    furnace = config.furnace
    top = min(furnace.chute.suspension_depth, float(np.min(structure.depth)))
    bottom = max(float(np.max(structure.depth[0])), result.stock_line) + 0.3
    z = np.linspace(top, bottom, 200)
    ax.plot(furnace.wall_radius(z), z, color="black", linewidth=2.0)
    ax.axvline(0.0, color="grey", linewidth=0.8, linestyle=":")
    ax.axhline(result.stock_line, color="tab:blue", linestyle="--", linewidth=1.0,
               label=f"stock line {result.stock_line:g} m")
    ax.axhline(result.reference_stock_line, color="tab:green", linestyle=":", linewidth=1.0,
               label=f"reference {result.reference_stock_line:g} m")
    ax.set_xlim(0.0, float(furnace.wall_radius(bottom)) * 1.04)
    ax.set_ylim(bottom, top)
    ax.set_xlabel("radius r [m]")
    ax.set_ylabel("depth below the zero stock line z [m]")
    ax.set_title("burden profile, layers and trajectories")


def _draw_trajectories(ax, config, result):
    for material, radius, depth in _trajectory_points(config, result):
        for r, z in zip(radius, depth):
            ax.plot(r, z, color=COLOURS[config.material(material).kind], linewidth=0.8, alpha=0.8)
    ax.legend(loc="lower left", fontsize=8)


def _trajectory_points(config, result):
    """The streams of the gears charged, at their corrected angles, from the result or recomputed."""
    if result.trajectories is not None:
        by_material = {}
        for path in result.trajectories:
            by_material.setdefault(path.material, []).append((path.radius, path.depth))
        return [(m, [p[0] for p in paths], [p[1] for p in paths]) for m, paths in by_material.items()]
    d = result.diagnostics
    chain = BurdenChain(config, Scene(d.preset, d.effects, ("trajectories",)))
    points = []
    for material in dict.fromkeys(a.material for a in result.angles):
        angles = [a.corrected_angle for a in result.angles if a.material == material]
        angles = [a for a in angles if np.isfinite(a)]
        if angles:
            run = chain.trajectories(material, angles, result.stock_line)
            points.append((material, list(run.radius), list(run.depth)))
    return points


def _draw_ratio(ax, ratio):
    ax.set_xlabel("r/R [-]")
    ax.set_title("radial distribution of the charge on top")
    if ratio is None:
        ax.text(0.5, 0.5, "no ore layer on coke on top:\nno ore/coke ratio", ha="center", va="center",
                transform=ax.transAxes)
        return
    ax.plot(ratio.r_over_R, ratio.ore_fraction, color=COLOURS["ore"], label="ore fraction t_o/(t_o+t_c)")
    ax.set_ylim(0.0, 1.0)
    ax.set_ylabel("ore fraction [-]")
    twin = ax.twinx()
    twin.plot(ratio.r_over_R, ratio.ore_to_coke, color="tab:blue", linestyle="--", label="ore/coke t_o/t_c")
    twin.set_ylabel("ore/coke thickness ratio [-]")
    lines = ax.get_lines() + twin.get_lines()
    ax.legend(lines, [line.get_label() for line in lines], loc="upper left", fontsize=8)

"""Figures of a charge and of a correction for the CLI and the API: matplotlib ``Figure`` objects,
never pyplot state.

:func:`charge_figure` draws what a process engineer compares with the paper's Figs. 12-13: on
the left the burden profile, the layers in the throat and upper stack shaded by age, the wall,
the stock lines and each gear's stream down to where it landed, at its corrected angle and, where
the correction moved it, at its nominal angle; on the right the radial ore fraction and ore/coke
ratio of the charge on top. :func:`correction_figure` draws the correction itself (Eq. 12) at one
stock line, and :func:`correction_table_figure` the corrected angles across many.
"""

from __future__ import annotations

import io
from collections import Counter

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D

from burden.model import BurdenChain, FurnaceConfig, Scene
from burden.model.descent import layer_structure
from burden.model.errors import InvalidInput, shown_name

from .present import degrees

COLOURS = {"ore": "#b5562b", "coke": "#3b3b3b"}
FADE = (0.3, 0.85)
"""How far towards white a layer's colour is drawn: the newest layer's, then the oldest's (the streams
keep the full colour, so they show over the layer they laid)."""
MOVED_DEG = 0.005
"""A gear whose correction is smaller than this [deg] gets no nominal stream: the two would coincide."""
LABEL_GAP = 0.03
"""Least distance between two stream labels, as a fraction of the axis width."""
LABEL_DROP = 0.06
"""Stream labels hang this far below the landing, as a fraction of the axis height."""
LABEL_ROOM = 0.22
"""Room under the deeper stock line for the stream labels hung there, as a fraction of the axis height
(the labels' length is fixed on the page, not in metres)."""
HUES = 10
"""Gears get the hues of matplotlib's ``tab20`` pairs, outermost first; past ten they repeat."""


def charge_figure(result, config: FurnaceConfig) -> Figure:
    """The burden profile with each gear's stream and the layers, and the ore/coke ratio beside it.

    Each stream ends where its gear landed: the last revolution of the gear in the charge's
    profile, on the flat stock line with ``landing: stock_line``, on the surface the revolutions
    before it left with ``landing: surface``, or at the wall after a collision. A gear the
    correction moved also has its stream at the nominal angle, dashed, down to the same depth.

    Parameters
    ----------
    result : burden.model.scene.ChainResult
        A run with the ``profile`` output (the charge laid); a single batch (one dump) is enough.
    config : FurnaceConfig
        The furnace the result was computed for.
    """
    if result.bed is None or result.profile is None:
        raise InvalidInput("outputs", "the result holds no charge: ask for the profile output")
    figure = Figure(figsize=(12.5, 6.4), layout="constrained")
    left, right = figure.subplots(1, 2, width_ratios=(1.6, 1.0))
    structure = result.layers or layer_structure(result.bed, config.furnace, config.memory_depth)
    handles = _draw_layers(left, structure)
    _draw_furnace(left, config, result.stock_line, result.reference_stock_line, structure)
    handles += _draw_streams(left, config, result)
    left.legend(*zip(*handles), handler_map={tuple: HandlerTuple(ndivide=None, pad=0)}, handlelength=4.0,
                loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8, frameon=False)
    _draw_ratio(right, result.ratio_profile)
    d = result.diagnostics
    figure.suptitle(f"{literal(config.name)}: stock line {result.stock_line:g} m, reference "
                    f"{result.reference_stock_line:g} m\n{scene_caption(d.preset, d.effects)}", fontsize=11)
    return figure


def correction_figure(result, config: FurnaceConfig) -> Figure:
    """Each gear's stream at its nominal angle (dashed) and at its corrected angle (solid), a panel per material.

    The nominal stream runs down to the deeper of the two stock lines and is marked where it
    meets the reference stock line (``L``, open circle); the corrected stream lands on the measured
    stock line at the target ``L'`` (filled circle). The dotted segment from ``L`` to ``L'`` is the
    correction's shift of the target (Eq. 12's by default). A gear without a corrected angle has its
    status as label. The labels hang below the deeper of the two stock lines, clear of both.

    Parameters
    ----------
    result : burden.model.scene.ChainResult
        A correction (the ``angles`` output) at one stock line.
    config : FurnaceConfig
    """
    materials = list(dict.fromkeys(a.material for a in result.angles))
    figure = Figure(figsize=(6.2 * len(materials), 6.6), layout="constrained")
    axes = np.atleast_1d(figure.subplots(1, len(materials), sharey=True))
    d = result.diagnostics
    chain = BurdenChain(config, Scene(d.preset, d.effects, ("trajectories",)))
    hues = gear_hues(a.gear for a in result.angles)
    deeper = max(result.stock_line, result.reference_stock_line)
    for ax, material in zip(axes, materials):
        gears = [a for a in result.angles if a.material == material]
        _draw_furnace(ax, config, result.stock_line, result.reference_stock_line)
        nominal = chain.trajectories(material, [g.chute_angle for g in gears], deeper)
        labels = []
        for i, g in enumerate(gears):
            colour = gear_colour(hues[g.gear])
            ax.plot(nominal.radius[i], nominal.depth[i], color=colour, linestyle="--", linewidth=0.9)
            ax.plot(g.reference_falling_point, result.reference_stock_line, "o", mfc="white", mec=colour, ms=5)
            if not np.isfinite(g.corrected_angle):
                labels.append((g.reference_falling_point, result.reference_stock_line,
                               f"{g.gear}: {g.status}", colour))
                continue
            corrected = chain.trajectories(material, g.corrected_angle, result.stock_line)
            ax.plot(corrected.radius[0], corrected.depth[0], color=colour, linewidth=1.5)
            ax.plot(g.falling_point, result.stock_line, "o", color=colour, ms=5)
            ax.plot([g.reference_falling_point, g.target_falling_point],
                    [result.reference_stock_line, result.stock_line], color=colour, linestyle=":")
            labels.append((g.falling_point, result.stock_line,
                           _angle_label(g.gear, g.chute_angle, g.corrected_angle), colour))
        _label_streams(ax, labels, below=deeper)
        ax.set_title(literal(material))
    for ax in axes[1:]:
        ax.set_ylabel("")
    figure.legend(handles=_correction_legend(d.correction), loc="outside lower center", ncol=3, fontsize=9,
                  frameon=False)
    figure.suptitle(f"{literal(config.name)}: nominal against corrected chute angles at a {result.stock_line:g} m "
                    f"stock line (reference {result.reference_stock_line:g} m), {d.correction} correction\n"
                    f"{scene_caption(d.preset, d.effects)}", fontsize=11)
    return figure


def correction_table_figure(table, config: FurnaceConfig, scene: Scene) -> Figure:
    """The corrected angle of every gear against the stock line, one panel per material.

    Each gear's nominal angle is marked at the reference stock line, where the correction
    leaves it unchanged; a stock line at which a gear cannot be charged leaves a gap.

    Parameters
    ----------
    table : burden.model.scene.TableRun
    config : FurnaceConfig
    scene : Scene
        The scene the table was computed with (named in the title).
    """
    materials = list(dict.fromkeys(table.materials))
    figure = Figure(figsize=(6.2 * len(materials), 5.6), layout="constrained")
    axes = np.atleast_1d(figure.subplots(1, len(materials), sharey=True))
    hues = gear_hues(g.number for g in table.gears)
    for ax, material in zip(axes, materials):
        for column, (m, gear) in enumerate(zip(table.materials, table.gears)):
            if m != material:
                continue
            colour = gear_colour(hues[gear.number])
            ax.plot(table.corrections.stock_line, np.degrees(table.corrections.corrected_angle[:, column]),
                    color=colour, marker=".",
                    linewidth=1.2, label=f"gear {gear.number}, nominal {degrees(gear.chute_angle):g}°")
            ax.plot(table.reference_stock_line, degrees(gear.chute_angle), "*", color=colour, ms=9)
        ax.axvline(table.reference_stock_line, color="tab:green", linestyle=":", linewidth=1.0)
        ax.set_title(f"{literal(material)}: corrected angle (* nominal at the reference "
                     f"{table.reference_stock_line:g} m)", fontsize=10)
        ax.set_xlabel("stock line [m]")
        ax.legend(fontsize=8, loc="upper right")
    axes[0].set_ylabel("corrected chute angle [deg]")
    figure.suptitle(f"{literal(config.name)}: corrected chute angles across stock lines\n"
                    f"{scene_caption(scene.preset, scene.effects)}", fontsize=11)
    return figure


def file_formats() -> list[str]:
    """The file extensions (without the dot) a figure can be saved to, as matplotlib lists them; ``pgf``
    only where its TeX system is installed, as matplotlib needs one to write it."""
    import shutil

    from matplotlib import rcParams

    return sorted(f for f in Figure().canvas.get_supported_filetypes()
                  if f != "pgf" or shutil.which(rcParams["pgf.texsystem"]))


def png_bytes(figure: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG bytes."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def literal(text: str) -> str:
    """A name from a furnace file or a trace, drawn as typed (as :func:`~burden.model.errors.shown_name`
    echoes it: an ESC as ``\\x1b``, which no font has a glyph for): matplotlib reads ``$...$`` as
    mathtext, which garbles ``BF $5 and $6`` and fails the whole figure on ``$\\frac{1}$``."""
    return shown_name(text).replace("$", r"\$")


def scene_caption(preset: str, effects) -> str:
    """The preset and every effect, by the names a scene gives them (``--effect`` on the CLI)."""
    k = f"k = {effects.constant_k:g}" if effects.attenuation == "constant" else f"k {effects.attenuation}"
    landing = "burden surface" if effects.landing == "surface" else "flat stock line"
    return ", ".join([f"{preset} model: v0 {'from Eqs. 5-7' if effects.initial_velocity else '= 0'}", k,
                      f"chute rotation {effects.chute_rotation}",
                      "Coriolis side-wall friction" if effects.coriolis else "no Coriolis",
                      f"landing on the {landing}"])


def gear_hues(numbers) -> dict[int, int]:
    """A hue index per gear number, the outermost (highest) gear first."""
    return {n: i % HUES for i, n in enumerate(sorted(set(numbers), reverse=True))}


def gear_colour(hue: int, light: bool = False):
    """The gear's colour: ``tab20``'s dark shade of the hue, or its light one."""
    return colormaps["tab20"](2 * hue + int(light))


def spread(positions, gap: float, low: float = -np.inf, high: float = np.inf) -> list[float]:
    """``positions`` (rising) moved apart until neighbours are ``gap`` apart, kept in ``[low, high]``
    where they fit, each moved as little as the order allows (for labels that must not overlap)."""
    placed = []
    for p in positions:
        placed.append(max(p, placed[-1] + gap if placed else low))
    for i in reversed(range(len(placed))):
        placed[i] = min(placed[i], placed[i + 1] - gap if i + 1 < len(placed) else high)
    return placed


def _faded(colour: str, fraction: float):
    return tuple(c + (1.0 - c) * fraction for c in to_rgb(colour))


def _draw_layers(ax, structure) -> list[tuple]:
    """The layers, newest in its kind's colour and older ones paler; legend entries per kind."""
    kinds = Counter(structure.kinds)
    drawn: dict[str, list] = {}
    for i in reversed(range(len(structure.kinds))):
        kind = structure.kinds[i]
        patches = drawn.setdefault(kind, [])
        fade = FADE[0] + (FADE[1] - FADE[0]) * len(patches) / max(kinds[kind] - 1, 1)
        lower_r, lower_z = structure.radius[i], structure.depth[i]
        upper_r, upper_z = structure.radius[i + 1], structure.depth[i + 1]
        patches += ax.fill(np.concatenate([lower_r, upper_r[::-1]]), np.concatenate([lower_z, upper_z[::-1]]),
                           color=_faded(COLOURS[kind], fade), edgecolor=COLOURS[kind], linewidth=0.5)
    surface, = ax.plot(structure.radius[-1], structure.depth[-1], color="black", linewidth=1.2)
    return [(tuple(patches), f"{kind} layers, newest to oldest") for kind, patches in drawn.items()] + [
        (surface, "burden surface")]


def _draw_furnace(ax, config, stock_line, reference, structure=None):
    """The wall, the axis, the measured and reference stock lines, and the limits and labels; the
    axis reaches under the deeper stock line by :data:`LABEL_ROOM` of its height, for the stream
    labels hung there (and under the layers of ``structure``)."""
    furnace = config.furnace
    deeper, top = max(stock_line, reference), furnace.chute.suspension_depth
    if structure is not None:
        top = min(top, float(np.min(structure.depth)))
    bottom = deeper + LABEL_ROOM * (deeper - top) / (1.0 - LABEL_ROOM)
    if structure is not None:
        bottom = max(float(np.max(structure.depth[0])) + 0.3, bottom)
    z = np.linspace(top, bottom, 200)
    ax.plot(furnace.wall_radius(z), z, color="black", linewidth=2.0)
    ax.axvline(0.0, color="grey", linewidth=0.8, linestyle=":")
    ax.axhline(stock_line, color="tab:blue", linestyle="--", linewidth=1.0,
               label=f"stock line {stock_line:g} m")
    ax.axhline(reference, color="tab:green", linestyle=":", linewidth=1.0, label=f"reference {reference:g} m")
    ax.set_xlim(0.0, float(furnace.wall_radius(bottom)) * 1.04)
    ax.set_ylim(bottom, top)
    ax.set_xlabel("radius r [m]")
    ax.set_ylabel("depth below the zero stock line z [m]")


def _draw_streams(ax, config, result) -> list[tuple]:
    """Each gear's stream to where it landed (see :func:`charge_figure`); legend entries."""
    d = result.diagnostics
    chain = BurdenChain(config, Scene(d.preset, d.effects, ("trajectories",)))
    nominal = {(a.material, a.gear): a.chute_angle for a in result.angles}
    landed = {(b.material, r.gear): r for b in result.profile.batches for r in b.rings}  # a gear's last ring
    labels, moved = [], False
    for material in dict.fromkeys(m for m, _ in landed):
        colour = COLOURS[config.material(material).kind]
        rings = [(gear, ring) for (m, gear), ring in landed.items() if m == material]
        for (gear, ring), depth in zip(rings, _landing_depths(chain, config, result, material, rings)):
            run = chain.trajectories(material, [ring.chute_angle, nominal[material, gear]], depth)
            ax.plot(run.radius[0], run.depth[0], color=colour, linewidth=1.1)
            if abs(degrees(nominal[material, gear]) - degrees(ring.chute_angle)) >= MOVED_DEG:
                ax.plot(run.radius[1], run.depth[1], color=colour, linewidth=0.9, linestyle="--", alpha=0.55)
                moved = True
            labels.append((run.radius[0][-1], run.depth[0][-1],
                           _angle_label(gear, nominal[material, gear], ring.chute_angle), colour))
    _label_streams(ax, labels)
    handles = [(Line2D([], [], color="black", linewidth=1.1), "stream at the corrected angle, to its landing")]
    if moved:
        handles.append((Line2D([], [], color="black", linewidth=0.9, linestyle="--", alpha=0.55),
                        "stream at the nominal angle"))
    stock_lines = [line for line in ax.get_lines() if line.get_label().startswith(("stock line", "reference"))]
    return handles + [(line, line.get_label()) for line in stock_lines]


def _landing_depths(chain, config, result, material, rings) -> list[float]:
    """The depth [m] where each gear's last ring landed: the stock line, or with ``landing: surface``
    the depth of its stream at the ring's falling point (from the stream followed to the bottom)."""
    if result.diagnostics.effects.landing == "stock_line":
        return [result.stock_line] * len(rings)
    run = chain.trajectories(material, [ring.chute_angle for _, ring in rings], config.furnace.bottom_depth)
    return [float(np.interp(ring.falling_point, r, z)) for (_, ring), r, z in zip(rings, run.radius, run.depth)]


def _angle_label(gear: int, nominal: float, corrected: float) -> str:
    """``gear: corrected`` [deg], with the nominal angle first when the correction moved it."""
    if abs(degrees(nominal) - degrees(corrected)) < MOVED_DEG:
        return f"{gear}: {degrees(corrected):.2f}°"
    return f"{gear}: {degrees(nominal):g}°→{degrees(corrected):.2f}°"


def _label_streams(ax, labels, below: float = -np.inf):
    """Labels hung below the streams' ends (and below the depth ``below`` [m]), moved apart sideways
    so that none overlaps another."""
    if not labels:
        return
    labels = sorted(labels)
    (x0, x1), (bottom, top) = ax.get_xlim(), ax.get_ylim()
    xs = spread([x for x, *_ in labels], LABEL_GAP * (x1 - x0), x0, x1)
    for x, (r, z, text, colour) in zip(xs, labels):
        ax.annotate(text, (r, z), xytext=(x, max(z, below) + LABEL_DROP * (bottom - top)), rotation=90, ha="center",
                    va="top", fontsize=7, color=colour,
                    arrowprops={"arrowstyle": "-", "color": colour, "linewidth": 0.5},
                    bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.85})


TARGET_LABELS = {"eq12": "L' = L + r_w(h) - r_w(h_ref) (Eq. 12)", "path_line": "L' = L r_w(h)/r_w(h_ref) (path line)",
                 "ratio_profile": "L' where the charge matches the reference ore/coke profile"}
"""How the legend names each correction's target."""


def _correction_legend(correction: str):
    grey = "dimgrey"
    return [Line2D([], [], color=grey, linestyle="--", linewidth=0.9, marker="o", mfc="white", mec=grey,
                   label="nominal angle, and its falling point L at the reference stock line"),
            Line2D([], [], color=grey, linewidth=1.5, marker="o",
                   label="corrected angle, and its falling point L' at the measured stock line"),
            Line2D([], [], color=grey, linestyle=":", label=TARGET_LABELS[correction])]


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
    twin.set_ylim(bottom=0.0)  # a ratio of thicknesses: an axis below zero would only show a -0.0 tick
    twin.set_ylabel("ore/coke thickness ratio [-]")
    lines = ax.get_lines() + twin.get_lines()
    # below the panel: inside it, the legend hides the curves where they peak (r/R = 0 on a coke-poor axis)
    ax.legend(lines, [line.get_label() for line in lines], loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2,
              fontsize=8, frameon=False)

"""``burden charge``: lay a charge and print its burden profile, ore/coke ratio and layers."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from burden.model.errors import BurdenError, shown_name

from .app import app
from .options import (
    CokeOption,
    CorrectionOption,
    EffectOption,
    FurnaceOption,
    JsonOption,
    OreOption,
    PresetOption,
    ReferenceOption,
    StockLineOption,
    distinct_files,
    gear_note,
    make_chain,
    matrix_option,
    model_words,
    plot_option,
    print_json,
    print_warnings,
    refuse,
    save_figure,
)

SAMPLES = 13


def _cell(value, digits=3, width=7) -> str:
    return f"{value:{width}.{digits}f}" if value is not None else f"{'-':>{width}}"


@app.command()
def charge(
    stock_line: StockLineOption,
    reference: ReferenceOption = None,
    ore: OreOption = None,
    coke: CokeOption = None,
    ore_mass: Annotated[float | None, typer.Option(
        "--ore-mass", help="Ore batch mass [kg]; the furnace file's by default.")] = None,
    coke_mass: Annotated[float | None, typer.Option(
        "--coke-mass", help="Coke batch mass [kg]; the furnace file's by default.")] = None,
    cells: Annotated[int | None, typer.Option(
        "--cells", help="Radial grid cells of the profile model, 4 to 4096 [default: 120].")] = None,
    warmup: Annotated[int | None, typer.Option(
        "--warmup", help="Charges laid on the fresh bed before the one reported, 0 to 20 [default: 2].")] = None,
    plot: Annotated[Path | None, plot_option(
        "Draw the burden profile, trajectories, layers and ratio to this file; its extension names the format "
        "(.png, .pdf, .svg ...).")] = None,
    preset: PresetOption = "improved",
    effect: EffectOption = None,
    furnace: FurnaceOption = None,
    as_json: JsonOption = False,
    correction: CorrectionOption = None,
):
    """Burden profile, radial ore/coke ratio and layers of a charge at a stock line (paper Figs. 12-13)."""
    from burden.model.scene import OUTPUTS

    from .. import present

    numerics = {k: v for k, v in (("grid_cells", cells), ("warmup_charges", warmup)) if v is not None}
    try:
        distinct_files({"--plot": plot}, (furnace,))
        chain = make_chain(furnace, preset, effect, tuple(OUTPUTS), numerics, correction)
        matrix = matrix_option(chain.config, ore, coke)
        batches = _batches(chain.config, matrix, {"ore": ore_mass, "coke": coke_mass})
        result = chain.run(stock_line, reference, matrix, batches)
        if plot is not None:
            from .. import plots

            save_figure(plots.charge_figure(result, chain.config), plot)
    except BurdenError as exc:
        refuse(exc)
    answer = present.correction_answer(result, chain.scene.outputs)
    if as_json:
        print_json(answer)
        return
    _print_tables(chain, result, answer)
    if plot is not None:
        typer.echo(f"plot written to {shown_name(plot)}")


def _batches(config, matrix, given: dict) -> list[tuple[str, float]]:
    """``(material, mass [kg])`` of each material of ``matrix`` in charging order: the mass of
    ``--<material>-mass`` where given (refused naming it), else the furnace file's."""
    masses = dict(config.batch_mass)
    for material, mass in given.items():
        if mass is None:
            continue
        option = f"--{material}-mass"
        if material not in matrix.sequence:
            raise BurdenError(option, f"this matrix charges no {material}, only {', '.join(matrix.sequence)}")
        config.check_batch_mass(material, mass, option)
        masses[material] = mass
    for material in matrix.sequence:
        if material not in masses:  # a material --ore or --coke added, of no nominal batch
            raise BurdenError(f"--{material}-mass", f"give the mass [kg] of the {material} batch: the furnace "
                                                    f"file has no nominal one")
    return [(m, masses[m]) for m in matrix.sequence]


def _print_tables(chain, result, answer):
    import numpy as np

    p = result.profile
    typer.echo(f"charge at a {result.stock_line:g} m stock line (reference {result.reference_stock_line:g} m), "
               f"{model_words(chain.scene.preset, chain.scene.effects)}, {chain.config.name}; {p.warmup_charges} "
               "warm-up charges before it")
    typer.echo(f"{'material':>8} {'gear':>4} {'angle':>7} {'corr.':>7} {'L [m]':>7} {'rings':>5}")
    for g in answer.gears:
        typer.echo(f"{g.material:>8} {g.gear:4d} {g.angle_deg:7.2f} {_cell(g.corrected_angle_deg, 2)} "
                   f"{_cell(g.falling_point_m)} {g.rings:5d}  {gear_note(g)}")
    print_warnings(answer)
    typer.echo("\nburden profile: surface depth z [m] after the charge")
    rows = np.linspace(0, len(p.surface.radius) - 1, SAMPLES).round().astype(int)
    typer.echo("  r [m] " + " ".join(f"{p.surface.radius[i]:6.2f}" for i in rows))
    typer.echo("  z [m] " + " ".join(f"{p.surface.depth[i]:6.2f}" for i in rows))
    for b in p.batches:
        typer.echo(f"  {b.material}: {b.mass:,.0f} kg = {b.volume:.3f} m^3 in {sum(r.rings for r in b.rings)} rings, "
                   f"laid {b.laid_volume:.3f} m^3; descended {b.descent.volume:.3f} m^3 first")
    r = result.ratio_profile
    if r is None:
        typer.echo("\nno ore layer lies on coke on top: no ore/coke ratio")
    else:
        ratio = answer.ratio_profile
        typer.echo(f"\nradial ore/coke ratio ({r.ore_material} on {r.coke_material}; ore/coke is '-' where the "
                   f"coke is thinner than {r.min_coke_thickness * 1000:g} mm)")
        typer.echo(f"{'r [m]':>7} {'r/R':>6} {'t_o [m]':>7} {'t_c [m]':>7} {'ore fr.':>7} {'ore/coke':>8}")
        for i in rows:
            typer.echo(f"{ratio.r_m[i]:7.3f} {ratio.r_over_R[i]:6.3f} {ratio.ore_thickness_m[i]:7.3f} "
                       f"{ratio.coke_thickness_m[i]:7.3f} {_cell(ratio.ore_fraction[i])} "
                       f"{_cell(ratio.ore_to_coke[i], 3, 8)}")
    s = result.layers
    typer.echo(f"\nlayers kept above the memory depth {s.memory_depth:g} m, newest first "
               f"({s.dropped_layers} older layers summarised)")
    typer.echo(f"{'material':>8} {'V [m^3]':>8} {'top at axis':>11} {'at wall':>8} [m]")
    for i in reversed(range(len(s.kinds))):
        typer.echo(f"{s.materials[i]:>8} {s.volume[i]:8.3f} {s.depth[i + 1][0]:11.3f} {s.depth[i + 1][-1]:8.3f}")
    typer.echo("\nstages")
    for stage in result.diagnostics.stages:
        residuals = ", ".join(f"{k} {v:.3g}" for k, v in stage.residuals.items())
        typer.echo(f"  {stage.name:<12} {stage.seconds * 1000:8.2f} ms  {residuals}")

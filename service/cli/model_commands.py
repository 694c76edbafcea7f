"""``burden trajectory`` and ``burden correct``: the trajectory model and the angle correction."""

from __future__ import annotations

import math
from typing import Annotated

import typer

from burden.model.errors import BurdenError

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
    fail,
    make_chain,
    matrix_option,
    print_json,
)


def _number(value, digits=3, width=8) -> str:
    return f"{value:{width}.{digits}f}" if value is not None else f"{'-':>{width}}"


@app.command()
def trajectory(
    stock_line: Annotated[float, typer.Option("--stock-line", help="Stock line depth [m].")] = 2.0,
    angles: Annotated[str, typer.Option("--angles", help="Chute angles [deg], comma-separated.")] = "20,25,30,35,40,45",
    material: Annotated[str, typer.Option("--material", help="Material name from the furnace file.")] = "sinter",
    preset: PresetOption = "improved",
    effect: EffectOption = None,
    furnace: FurnaceOption = None,
    points: Annotated[bool, typer.Option("--points", help="Include trajectory points in the JSON.")] = False,
    as_json: JsonOption = False,
):
    """Falling points of one material at several chute angles (paper Table 7 by default)."""
    from .. import present
    from ..matrix import parse_angles

    try:
        chain = make_chain(furnace, preset, effect, ("trajectories",))
        run = chain.trajectories(material, parse_angles(angles), stock_line)
    except BurdenError as exc:
        fail(exc)
    answer = present.trajectory_answer(run, with_points=points)
    if as_json:
        print_json(answer)
        return
    typer.echo(f"{material} at a {stock_line:g} m stock line, {preset} model, {chain.config.name}")
    typer.echo(f"{'angle':>7} {'v_b':>7} {'k':>6} {'v1':>7} {'v2':>7} {'L [m]':>7}  status")
    for r in answer.results:
        note = r.status + (" wall collision at %.2f m" % r.collision_depth_m if r.wall_collision else "")
        note += " (k extrapolated)" if r.attenuation_extrapolated else ""
        typer.echo(f"{r.angle_deg:7.2f} {_number(r.impact_speed_m_s, 2, 7)} {_number(r.attenuation, 3, 6)} "
                   f"{_number(r.speed_after_impact_m_s, 2, 7)} {_number(r.tip_speed_m_s, 2, 7)} "
                   f"{_number(r.falling_point_m, 3, 7)}  {note}")


@app.command()
def correct(
    stock_line: StockLineOption,
    reference: ReferenceOption = None,
    ore: OreOption = None,
    coke: CokeOption = None,
    preset: PresetOption = "improved",
    effect: EffectOption = None,
    furnace: FurnaceOption = None,
    as_json: JsonOption = False,
    correction: CorrectionOption = None,
):
    """Corrected chute angles per gear for a measured stock line (paper Sect. 3.4, Eq. 12)."""
    from .. import present

    try:
        chain = make_chain(furnace, preset, effect, ("angles",), correction=correction)
        result = chain.run(stock_line, reference, matrix_option(chain.config, ore, coke))
    except BurdenError as exc:
        fail(exc)
    answer = present.correction_answer(result, chain.scene.outputs)
    if as_json:
        print_json(answer)
        return
    shift = stock_line - result.reference_stock_line
    typer.echo(f"stock line {stock_line:g} m, reference {result.reference_stock_line:g} m "
               f"(H_d = {shift:+.3f} m), {preset} model")
    typer.echo(f"{'material':>8} {'gear':>4} {'angle':>7} {'corrected':>9} {'L_ref':>7} {'target':>7} {'L':>7}  status")
    for g in answer.gears:
        note = g.status + (" wall collision" if g.wall_collision else "")
        typer.echo(f"{g.material:>8} {g.gear:4d} {g.angle_deg:7.2f} {_number(g.corrected_angle_deg, 2, 9)} "
                   f"{_number(g.reference_falling_point_m, 3, 7)} {_number(g.target_falling_point_m, 3, 7)} "
                   f"{_number(g.falling_point_m, 3, 7)}  {note}")
    stage = result.diagnostics.stages[0]
    typer.echo(f"root search: {int(stage.residuals['iterations'])} iterations, tolerance "
               f"{math.degrees(stage.tolerances['angle_tolerance_rad']):.1e} deg, max residual "
               f"{stage.residuals['max_falling_point_residual_m']:.1e} m")

"""``burden trajectory`` and ``burden correct``: the trajectory model and the angle correction."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Annotated

import typer

from burden.model.errors import BurdenError, shown, shown_name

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
    checked,
    distinct_files,
    gear_note,
    make_chain,
    matrix_option,
    model_words,
    output_or_stdout,
    plot_option,
    print_json,
    print_warnings,
    refuse,
    save_figure,
    write_text,
)

StockLinesOption = Annotated[list[float] | None, typer.Option(
    "--stock-line", help="Measured stock line depth [m]. Repeat it for a table across stock lines.")]
RangeOption = Annotated[str | None, typer.Option(
    "--stock-lines", show_default=False, help="Stock lines START:STOP:STEP [m], STOP included, e.g. 1.4:4.0:0.2.")]
CsvOption = Annotated[str | None, typer.Option(
    "--csv", show_default=False, callback=checked(output_or_stdout),
    help="Write the corrected angles per stock line to this CSV file ('-': to stdout, instead of the table).")]
CorrectPlotOption = Annotated[Path | None, plot_option(
    "Draw to this file (.png, .pdf, .svg ...: its extension names the format): nominal against corrected "
    "streams at one stock line; the corrected angles against the stock line for several.", show_default=False)]


def _number(value, digits=3, width=8) -> str:
    if value is None:
        return f"{'-':>{width}}"
    return f"{round(value, digits) + 0.0:{width}.{digits}f}"  # + 0.0: -9.7e-17 is 0.00, not -0.00


@app.command()
def trajectory(
    stock_line: Annotated[float | None, typer.Option(
        "--stock-line", help="Stock line depth [m]; the furnace file's reference stock line by default.",
        show_default=False)] = None,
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
        stock_line = chain.config.reference_stock_line if stock_line is None else stock_line
        run = chain.trajectories(material, parse_angles(angles), stock_line)
    except BurdenError as exc:
        refuse(exc)
    answer = present.trajectory_answer(run, with_points=points)
    if as_json:
        print_json(answer)
        return
    typer.echo(f"{material} at a {stock_line:g} m stock line, {model_words(chain.scene.preset, chain.scene.effects)}, "
               f"{chain.config.name}")
    typer.echo(f"{'angle':>7} {'v_b':>7} {'k':>6} {'v1':>7} {'v2':>7} {'L [m]':>7}  status")
    for r in answer.results:
        note = r.status + (f" wall collision at {r.collision_depth_m:.2f} m" if r.wall_collision else "")
        note += " (k extrapolated)" if r.attenuation_extrapolated else ""
        typer.echo(f"{r.angle_deg:7.2f} {_number(r.impact_speed_m_s, 2, 7)} {_number(r.attenuation, 3, 6)} "
                   f"{_number(r.speed_after_impact_m_s, 2, 7)} {_number(r.tip_speed_m_s, 2, 7)} "
                   f"{_number(r.falling_point_m, 3, 7)}  {note}")


@app.command()
def correct(
    stock_line: StockLinesOption = None,
    stock_lines: RangeOption = None,
    reference: ReferenceOption = None,
    ore: OreOption = None,
    coke: CokeOption = None,
    preset: PresetOption = "improved",
    effect: EffectOption = None,
    furnace: FurnaceOption = None,
    csv_path: CsvOption = None,
    plot: CorrectPlotOption = None,
    as_json: JsonOption = False,
    correction: CorrectionOption = None,
):
    """Corrected chute angles per gear for a measured stock line (paper Sect. 3.4, Eq. 12).

    One stock line prints each gear's correction; several (--stock-line repeated, or
    --stock-lines) print one table of the corrected angles, a row per stock line.
    """
    from .. import present

    try:
        lines = list(stock_line or []) + (stock_line_range(stock_lines) if stock_lines else [])
        if not lines:
            raise BurdenError("--stock-line", "give a stock line [m] (--stock-line 3.0) or a range "
                                              "(--stock-lines 1.4:4.0:0.2)")
        if as_json and len(lines) > 1:
            raise BurdenError("--json", "answers one stock line; for several, use --csv")
        if as_json and csv_path == "-":
            raise BurdenError("--json", "prints to standard output, as --csv - does; give --csv a file name")
        distinct_files({"--plot": plot, "--csv": csv_path}, (furnace,))
        chain = make_chain(furnace, preset, effect, ("angles",), correction=correction)
        matrix = matrix_option(chain.config, ore, coke)
        result = chain.run(lines[0], reference, matrix) if len(lines) == 1 else None
        table = chain.correction_table(lines, reference, matrix) if result is None or csv_path else None
        if plot is not None:
            from .. import plots

            figure = (plots.correction_figure(result, chain.config) if result is not None
                      else plots.correction_table_figure(table, chain.config, chain.scene))
            save_figure(figure, plot)
        if csv_path not in (None, "-"):
            write_text(Path(csv_path), _csv_text(table, chain.config.name), "--csv")
    except BurdenError as exc:
        refuse(exc)
    if csv_path == "-":
        typer.echo(_csv_text(table, chain.config.name), nl=False)
        return
    if as_json:  # standard output holds the JSON alone, as with charge --json
        print_json(present.correction_answer(result, chain.scene.outputs))
        return
    if result is not None:
        _print_gears(result, present.correction_answer(result, chain.scene.outputs))
    else:
        _print_table(table, chain.config.name)
    if plot is not None:
        typer.echo(f"plot written to {shown_name(plot)}")
    if csv_path is not None:
        typer.echo(f"table written to {shown_name(csv_path)}")


def stock_line_range(text: str) -> list[float]:
    """``START:STOP:STEP`` [m] as the stock lines from START to STOP (included when on the grid)."""
    from burden.model.scene import MAX_TABLE_LINES

    try:
        start, stop, step = (float(part) for part in text.split(":"))
    except ValueError:
        raise BurdenError("--stock-lines",
                          f"expected START:STOP:STEP in metres, e.g. 1.4:4.0:0.2, got {shown(text)}") from None
    if not (all(map(math.isfinite, (start, stop, step))) and step > 0 and stop >= start):
        raise BurdenError("--stock-lines", "needs finite numbers, STEP > 0 and STOP >= START")
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count > MAX_TABLE_LINES:
        raise BurdenError("--stock-lines", f"gives {count:.6g} stock lines; a table holds at most {MAX_TABLE_LINES}")
    return [round(start + i * step, 9) for i in range(count)]


def _print_gears(result, answer):
    d = result.diagnostics
    typer.echo(f"stock line {result.stock_line:g} m, reference {result.reference_stock_line:g} m, "
               f"{d.correction} correction, {model_words(d.preset, d.effects)}")
    typer.echo(f"{'material':>8} {'gear':>4} {'angle':>7} {'corrected':>9} {'L_ref':>7} {'target':>7} {'L':>7}  status")
    for g in answer.gears:
        typer.echo(f"{g.material:>8} {g.gear:4d} {g.angle_deg:7.2f} {_number(g.corrected_angle_deg, 2, 9)} "
                   f"{_number(g.reference_falling_point_m, 3, 7)} {_number(g.target_falling_point_m, 3, 7)} "
                   f"{_number(g.falling_point_m, 3, 7)}  {gear_note(g)}")
    print_warnings(answer)
    stage = result.diagnostics.stages[0]
    typer.echo(f"root search: {int(stage.residuals['iterations'])} iterations, tolerance "
               f"{math.degrees(stage.tolerances['angle_tolerance_rad']):.1e} deg, max residual "
               f"{stage.residuals['max_falling_point_residual_m']:.1e} m")


def _table_rows(table):
    """``(stock line, corrected angles [deg] or None, notes)`` per stock line of a correction table."""
    from .. import present

    corrections = table.corrections
    for line, angles, statuses in zip(corrections.stock_line, corrections.corrected_angle, corrections.status):
        notes = [f"{m} {g.number}: {s}" for m, g, s in zip(table.materials, table.gears, statuses) if s != "ok"]
        yield float(line), [present.degrees(a) for a in angles], notes


def _print_table(table, furnace_name):
    from .. import present

    d = table.diagnostics
    typer.echo(f"corrected chute angles [deg], reference stock line {table.reference_stock_line:g} m, "
               f"{d.correction} correction, {model_words(d.preset, d.effects)}, {furnace_name}")
    columns = list(zip(table.materials, table.gears))
    typer.echo(f"{'gear':>14} " + " ".join(f"{m + ' ' + str(g.number):>8}" for m, g in columns))
    typer.echo(f"{'nominal [deg]':>14} " + " ".join(f"{present.degrees(g.chute_angle):8.2f}" for _, g in columns))
    typer.echo(f"{'stock line [m]':>14}")
    lines = [float(line) for line in table.corrections.stock_line]
    decimals = next((n for n in range(2, 7) if all(abs(round(line, n) - line) < 1e-9 for line in lines)), 6)
    for line, angles, notes in _table_rows(table):
        typer.echo(f"{line:14.{decimals}f} " + " ".join(_number(a, 2, 8) for a in angles)
                   + (f"  {'; '.join(notes)}" if notes else ""))


def _csv_text(table, furnace_name: str) -> str:
    """The table as CSV: a row per stock line, a column per gear (empty where it has no angle), the
    notes, and what the angles were computed for, the same on every row (so that the file says it alone)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    gears = (f"{m}_{g.number}_deg" for m, g in zip(table.materials, table.gears))
    writer.writerow(["stock_line_m", *gears, "notes", "reference_stock_line_m", "correction", "model", "furnace"])
    d = table.diagnostics
    scene = [f"{table.reference_stock_line:g}", d.correction, model_words(d.preset, d.effects), furnace_name]
    for line, angles, notes in _table_rows(table):
        writer.writerow([f"{line:g}", *("" if a is None else f"{a:.4f}" for a in angles), "; ".join(notes), *scene])
    return out.getvalue()

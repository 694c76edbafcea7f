"""``burden bench accuracy`` and ``burden bench speed``."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated

import typer

from burden.model.errors import BurdenError, shown

from .app import app
from .options import checked, distinct_files, fail, output_option, plot_option, program_command, save_figure, write_text

bench = typer.Typer(help="Benchmarks: what accuracy costs in time, and the speed targets.", no_args_is_help=True,
                    rich_markup_mode=None)
app.add_typer(bench, name="bench")


@bench.command()
def accuracy(
    quick: Annotated[bool, typer.Option(
        "--quick", help="Fewer settings and rounds: about 10 s on 2 cores.")] = False,
    csv_path: Annotated[Path | None, output_option("--csv", "Write the points to this CSV file.")] = None,
    plot: Annotated[Path | None, plot_option(
        "Draw error against time (log-log) to this file; its extension names the format (.png, .pdf, "
        ".svg ...).")] = None,
    only: Annotated[list[str] | None, typer.Option(
        "--only", help="Run only these knobs (repeatable); grid_cells is read as \"grid cells\".")] = None,
):
    """Error against a converged reference (or the paper's DEM) and median time, knob by knob."""
    from tqdm import tqdm

    from ..bench.accuracy import STUDIES
    from ..bench.report import accuracy_csv, accuracy_table

    names = list(dict.fromkeys(map(_knob, only or STUDIES)))  # a knob named twice runs once
    unknown = [given for given in only or () if _knob(given) not in STUDIES]
    try:
        if unknown:
            raise BurdenError("--only", f"unknown knob {shown(unknown[0])}; valid knobs are {', '.join(STUDIES)}")
        distinct_files({"--csv": csv_path, "--plot": plot})
    except BurdenError as exc:
        fail(exc)
    points = []
    for name in tqdm(names, desc="knobs", unit="knob", disable=None):
        points.extend(STUDIES[name](quick))
    typer.echo(accuracy_table(points))
    try:
        if csv_path:
            write_text(csv_path, accuracy_csv(points), "--csv")
        if plot:
            from ..bench.figures import accuracy_figure

            save_figure(accuracy_figure(points), plot, dpi=120)
    except BurdenError as exc:
        fail(exc)


def _knob(name: str) -> str:
    """A knob's name as :data:`~burden.service.bench.accuracy.STUDIES` spells it: ``grid_cells``, ``Grid-Cells``
    and ``grid cells`` alike, since a shell needs quotes around the spaces."""
    return " ".join(re.split(r"[\s_-]+", name.strip().lower()))


@bench.command()
def speed(
    quick: Annotated[bool, typer.Option("--quick", help="Fewer rounds, and 1,000 dumps instead of 10,000.")] = False,
    previous: Annotated[str | None, typer.Option(
        "--previous", callback=checked(program_command),
        help="The previous release's burden command (e.g. <its virtual environment>/bin/burden): its "
             "servers are measured side by side with this release's.")] = None,
    json_path: Annotated[Path | None, output_option("--json", "Write the targets and timings here.")] = None,
):
    """The speed and memory targets: medians of interleaved runs, against real burden serve processes."""
    from ..bench import speed as speed_bench
    from ..present import plain

    try:
        targets, timings = speed_bench.run(quick, previous)
    except BurdenError as exc:
        fail(exc)
    typer.echo(speed_bench.table(targets, timings))
    if json_path:
        _write_json(json_path, {"targets": [dict(plain(t), verdict=t.verdict) for t in targets],
                                "timings_s": plain(timings)})


@bench.command()
def isolation(
    whatifs: Annotated[int, typer.Option(
        "--whatifs", min=1, max=200, help="Clients posting costly what-ifs at once: more than the server's "
        "what-if workers and queue hold (11 or more with the defaults), so that it refuses some.")] = 24,
    samples: Annotated[int, typer.Option(
        "--samples", min=1, max=1000, help="Dumps and /healthz calls timed, idle and loaded.")] = 30,
    retry_after: Annotated[bool, typer.Option(
        "--retry-after/--no-retry-after", help="Whether the what-if clients wait the Retry-After of a 503.")] = True,
    json_path: Annotated[Path | None, output_option("--json", "Write the latencies here.")] = None,
):
    """A dump's and /healthz's latency while costly what-ifs run, against a real burden serve."""
    import dataclasses

    from ..bench import isolation as isolation_bench

    try:
        result = isolation_bench.run(whatifs, samples, retry_after)
    except BurdenError as exc:
        fail(exc)
    typer.echo(isolation_bench.table(result))
    if json_path:
        _write_json(json_path, dataclasses.asdict(result))


def _write_json(path: Path, data):
    """``data`` as indented JSON to ``path`` (``--json``); a failure ends the command with exit status 2."""
    import json

    try:
        write_text(path, json.dumps(data, indent=2), "--json")
    except BurdenError as exc:
        fail(exc)

"""``burden replay``: play stock-line traces as dumps against a running service and judge every answer."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from burden.model.errors import BurdenError, printable, shown, shown_name

from ..furnace_input import read_furnace
from .app import app
from .options import (
    checked,
    distinct_files,
    fail,
    given_path,
    output_option,
    plot_option,
    positive_seconds,
    save_figure,
    write_text,
)

if TYPE_CHECKING:
    from ..replay import Report

LONG_TRACE_ROWS = 50
"""A progress bar is drawn from this many rows on, and only on a terminal."""
LISTED_ERRORS = 40


@app.command()
def replay(
    traces: Annotated[list[Path], typer.Argument(
        help="Trace CSV files, played in the order given.", show_default=False, parser=given_path)],
    url: Annotated[str, typer.Option("--url", envvar="BURDEN_URL", help="Base URL of the running service.",
                                     callback=checked(service_url))],
    speed: Annotated[float, typer.Option(
        "--speed", help="Play the trace X times faster than recorded [-]; 0 (the default) plays as fast as "
                        "possible.")] = 0.0,
    report: Annotated[Path | None, output_option(
        "--report", "Write the full report as JSON to this file.")] = None,
    plot: Annotated[Path | None, plot_option(
        "Draw the stock line and the corrected angles over time to this file; its extension names the format "
        "(.png, .pdf, .svg ...).")] = None,
    api_key: Annotated[str | None, typer.Option(
        "--api-key", envvar="BURDEN_API_KEY", help="Sent as X-API-Key.", show_default=False,
        callback=checked(header_value))] = None,
    furnace: Annotated[Path | None, typer.Option(
        "--furnace", help="Take the default matrices from this furnace file instead of GET /v1/furnace.",
        parser=given_path, metavar="<path>")] = None,
    timeout: Annotated[float, typer.Option(
        "--timeout", help="Time to wait for each answer [s] (above 0, at most a day).",
        callback=checked(positive_seconds))] = 30.0,
):
    """Replay traces as dumps (POST /v1/dumps) and check every answer; exit 1 if any was not as expected.

    Rows without a matrix use the service's own (GET /v1/furnace), or the matrix of --furnace.
    """
    import httpx
    from tqdm import tqdm

    from .. import replay as engine

    try:
        distinct_files({"--report": report, "--plot": plot}, (*traces, furnace))
        config = read_furnace(furnace)  # the default furnace without --furnace
        loaded = [engine.read_trace(path, config.gears) for path in traces]  # a bad file is refused first
        with httpx.Client(base_url=url, timeout=timeout) as client:
            if furnace:
                matrices = engine.furnace_matrices(config)
            else:
                matrices, served = engine.service_furnace(client)
                if served != config.gears:  # the service's furnace numbers its gears otherwise
                    loaded = [engine.read_trace(path, served) for path in traces]
            total = sum(len(t.rows) for t in loaded)
            with tqdm(total=total, unit="dump", file=sys.stderr,
                      disable=not sys.stderr.isatty() or total < LONG_TRACE_ROWS) as bar:
                result = engine.Replayer(client, matrices, speed, api_key).play(loaded, bar.update)
    except BurdenError as exc:
        fail(exc)
    typer.echo(summary(result))
    try:
        _write_outputs(result, report, plot)
    except BurdenError as exc:
        fail(exc)
    raise typer.Exit(0 if result.ok else 1)


def service_url(value: str, option: str) -> str:
    """``value`` if it is an http or https URL with a host and, where it gives one, a port a socket can
    take (1-65535); else the error."""
    import httpx

    try:
        url = httpx.URL(value)
    except httpx.InvalidURL as exc:
        raise BurdenError(option, f"{shown(value)} is not a URL: {shown(str(exc), quoted=False)}") from None
    if url.scheme not in ("http", "https") or not url.host:
        raise BurdenError(option, f"expected the service's base URL, e.g. http://127.0.0.1:8000, got {shown(value)}")
    if url.port is not None and not 0 < url.port < 65536:
        raise BurdenError(option, f"port {url.port} is not one of 1-65535; give the port burden serve listens on")
    return value


def header_value(value: str | None, option: str) -> str | None:
    """``value`` if it can be sent as an HTTP header: printable ASCII; else the error."""
    if value is not None and not (value.isascii() and value.isprintable()):
        raise BurdenError(option, "an HTTP header holds printable ASCII only (no accents, no control characters); "
                                  "give the key the service was started with (BURDEN_API_KEY)")
    return value


def _write_outputs(result: Report, report: Path | None, plot: Path | None):
    """The report as JSON to ``report`` and its figure to ``plot``, where asked for."""
    if report:
        write_text(report, json.dumps(result.to_dict(), indent=2, allow_nan=False), "--report")
    if plot:
        from ..replay_plot import replay_figure

        save_figure(replay_figure(result), plot, dpi=120)


def summary(report: Report) -> str:
    """The replay in a few lines: counts, errors by kind, latency, corrected angles, rows with errors."""
    from .. import replay as engine

    unexpected = sum(not o.expected for o in report.outcomes)
    not_accepted = len(report.outcomes) - len(report.accepted)
    lines = [(f"replayed {len(report.traces)} trace(s), {len(report.outcomes)} rows: {len(report.accepted)} accepted, "
              f"{not_accepted} errors, {unexpected} not as expected")]
    if report.errors_by_kind():
        lines.append("errors by kind:")
        lines += [f"  {kind:24} {n['expected']:4d} expected {n['unexpected']:4d} unexpected"
                  for kind, n in report.errors_by_kind().items()]
    latency = report.latency_ms()
    if latency["requests"]:
        lines.append(f"latency over {latency['requests']} requests: " + ", ".join(
            f"p{p} {latency[f'p{p}']:.1f} ms" for p in engine.PERCENTILES))
    for table in report.angles_by_stock_line():
        lines += _angle_table(table)
    errors = [o for o in report.outcomes if o.kind != engine.ACCEPTED or not o.expected]
    if errors:
        lines.append("rows with errors:")
        lines += [f"  {'expected  ' if o.expected else 'UNEXPECTED'} {shown_name(o.trace)}:{o.line} "
                  f"{shown_name(o.dump_id or '-')} (expect {o.expect}) {o.kind}: {printable(o.reason)}"
                  for o in errors[:LISTED_ERRORS]]
        if len(errors) > LISTED_ERRORS:
            lines.append(f"  ... and {len(errors) - LISTED_ERRORS} more (--report lists every row)")
    return "\n".join(lines)


def _angle_table(table: dict) -> list[str]:
    gears = list(table["nominal_angle_deg"])
    nominal = ",".join(f"{a:g}" for a in table["nominal_angle_deg"].values())
    lines = [f"corrected angle [deg] of {shown_name(table['material'])} against the stock line, nominal {nominal}:",
             f"  {'stock line [m]':>14} {'dumps':>5} " + " ".join(f"{'gear ' + g:>7}" for g in gears)]
    for row in table["bins"]:
        lines.append(f"  {row['stock_line_m']:14.1f} {row['dumps']:5d} "
                     + " ".join(f"{row['corrected_angle_deg'][g]:7.2f}" for g in gears))
    return lines

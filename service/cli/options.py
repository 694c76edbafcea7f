"""Options shared by the ``burden`` commands, and their conversion to model objects.

Only typer and the standard library are imported here: ``burden --help`` must not pay for
numpy, pydantic or the web stack. Commands import what they need when they run.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from burden.model.errors import BurdenError

if TYPE_CHECKING:
    from pydantic import BaseModel

    from burden.model import BurdenChain, FurnaceConfig
    from burden.model.charging import ChargingMatrix

FurnaceOption = Annotated[Path | None, typer.Option(
    "--furnace", help="Furnace TOML file; the paper's 1080 m^3 furnace by default.")]
PresetOption = Annotated[str, typer.Option("--preset", help="Trajectory model: improved (default) or original.")]
EffectOption = Annotated[list[str] | None, typer.Option(
    "--effect", help="Override an effect, e.g. coriolis=true, landing=surface, chute_rotation=physical. Repeatable.")]
JsonOption = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
StockLineOption = Annotated[float, typer.Option("--stock-line", help="Measured stock line depth [m].")]
ReferenceOption = Annotated[float | None, typer.Option(
    "--reference", help="Specified stock line [m]; the furnace file's by default.")]
OreOption = Annotated[str | None, typer.Option(
    "--ore", help="Ore matrix as angles/rings[/gears], e.g. 42,40,38,35,31/3,3,3,3,2.")]
CokeOption = Annotated[str | None, typer.Option("--coke", help="Coke matrix, same notation.")]
CorrectionOption = Annotated[str | None, typer.Option(
    "--correction", help="Chute-angle correction: eq12 (the paper's), path_line or ratio_profile; the furnace "
                         "file's by default.")]


def load_config(path: Path | None) -> FurnaceConfig:
    from burden.model import default_furnace, load_furnace

    return default_furnace() if path is None else load_furnace(path)


def parse_effects(items: list[str] | None) -> dict:
    """``key=value`` pairs; values are read as JSON where they can be (true, 0.8), else as text."""
    effects = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep:
            raise BurdenError("--effect", f"expected key=value, got {item!r}")
        try:
            effects[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            effects[key.strip()] = text.strip()
    return effects


def make_chain(furnace: Path | None, preset: str, effects: list[str] | None, outputs=("angles",),
               numerics: dict | None = None, correction: str | None = None) -> BurdenChain:
    from burden.model import BurdenChain, Scene

    return BurdenChain(load_config(furnace), Scene.build(preset, parse_effects(effects), outputs, numerics, correction))


def matrix_option(config: FurnaceConfig, ore: str | None, coke: str | None) -> ChargingMatrix:
    """The furnace file's matrix, with ``--ore`` / ``--coke`` replacing a material's gears."""
    from ..matrix import parse_notation

    return config.matrix.with_gears({name: parse_notation(text, f"--{name}", config.gears)
                                     for name, text in (("ore", ore), ("coke", coke)) if text is not None})


def output_file(path: Path | None, option: str) -> Path | None:
    """``path`` if a file can be written there, checked before any work is done; else the error."""
    if path is None:
        return None
    if path.is_dir():
        raise BurdenError(option, f"{path} is a folder; give a file name")
    if not path.parent.is_dir():
        raise BurdenError(option, f"the folder {path.parent} does not exist")
    return path


def gear_note(gear) -> str:
    """A gear's status and warnings for a table row (``ok``, ``ok; wall_collision``)."""
    return "; ".join([gear.status, *gear.warnings])


def print_warnings(answer):
    """The answer's warnings as sentences below a table, so that an operator sees them."""
    for warning in answer.warnings:
        typer.echo(f"warning: {warning.message}")


def print_json(answer: BaseModel):
    """An answer model as the service sends it."""
    typer.echo(answer.model_dump_json(indent=2, exclude_unset=True))


def fail(exc: BurdenError):
    """Print a domain error the way the service reports it, and exit with status 2."""
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(2)

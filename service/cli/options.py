"""Options shared by the ``burden`` commands, and their conversion to model objects (degrees in,
radians out)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from burden.model import BurdenChain, FurnaceConfig, Scene, default_furnace, load_furnace
from burden.model.errors import BurdenError

FurnaceOption = Annotated[Optional[Path], typer.Option("--furnace", help="Furnace TOML file; the paper's 1080 m^3 furnace by default.")]
PresetOption = Annotated[str, typer.Option("--preset", help="Trajectory model: improved (default) or original.")]
EffectOption = Annotated[Optional[list[str]], typer.Option("--effect", help="Override an effect, e.g. coriolis=true, landing=surface, chute_rotation=physical. Repeatable.")]
JsonOption = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
StockLineOption = Annotated[float, typer.Option("--stock-line", help="Measured stock line depth [m].")]
ReferenceOption = Annotated[Optional[float], typer.Option("--reference", help="Specified stock line [m]; the furnace file's by default.")]
OreOption = Annotated[Optional[str], typer.Option("--ore", help="Ore matrix as angles/rings[/gears], e.g. 42,40,38,35,31/3,3,3,3,2.")]
CokeOption = Annotated[Optional[str], typer.Option("--coke", help="Coke matrix, same notation.")]


def load_config(path: Path | None) -> FurnaceConfig:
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
               numerics: dict | None = None) -> BurdenChain:
    config = load_config(furnace)
    return BurdenChain(config, Scene.build(preset, parse_effects(effects), outputs, numerics))


def parse_angles(text: str, field: str = "--angles") -> list[float]:
    """Comma-separated degrees, as radians."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise BurdenError(field, f"expected comma-separated numbers of degrees, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise BurdenError(field, "expected at least one finite angle in degrees")
    return [math.radians(v) for v in values]


def parse_matrix_rows(text: str, field: str) -> list[tuple[int, float, int]]:
    """The paper's notation ``angles/rings[/gears]``, e.g. ``42,40,38,35,31/3,3,3,3,2``.

    Gears are numbered down from 9 (the paper's outermost gear) unless a third part names them.
    """
    parts = text.split("/")
    if len(parts) not in (2, 3):
        raise BurdenError(field, "expected angles/rings[/gears], e.g. 42,40,38/3,3,2")
    angles = parse_angles(parts[0], field)
    try:
        rings = [int(v) for v in parts[1].split(",")]
        gears = [int(v) for v in parts[2].split(",")] if len(parts) == 3 else list(range(9, 9 - len(angles), -1))
    except ValueError:
        raise BurdenError(field, "rings and gears must be integers") from None
    if not len(angles) == len(rings) == len(gears):
        raise BurdenError(field, f"{len(angles)} angles, {len(rings)} ring counts and {len(gears)} gears")
    return list(zip(gears, angles, rings))


def matrix_option(config: FurnaceConfig, ore: str | None, coke: str | None):
    """The furnace file's matrix, with ``--ore`` / ``--coke`` replacing a material's gears."""
    return config.matrix.with_gears({name: parse_matrix_rows(text, f"--{name}")
                                     for name, text in (("ore", ore), ("coke", coke)) if text is not None})


def fail(exc: BurdenError):
    """Print a domain error the way the service reports it, and exit with status 2."""
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(2)

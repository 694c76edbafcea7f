"""Options shared by the ``burden`` commands, and their conversion to model objects.

Only typer and the standard library are imported here: ``burden --help`` must not pay for
numpy, pydantic or the web stack. Commands import what they need when they run.
"""

from __future__ import annotations

import errno
import json
import os
import re
import secrets
import stat
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, BinaryIO

import typer

from burden.model.errors import BurdenError, printable, shown, shown_name

from ..furnace_input import read_furnace

if TYPE_CHECKING:
    from pydantic import BaseModel

    from burden.model import BurdenChain, FurnaceConfig
    from burden.model.charging import ChargingMatrix


def given_path(text: str) -> Path:
    """A file option's or argument's text as a path, the parser of each: an empty one is refused, which
    ``Path`` would take for the current folder (``"$PLOT"`` unset was ". is a folder, not a file")."""
    if not text.strip():
        raise typer.BadParameter("is empty or blank; give a file's name")
    return Path(text)


FurnaceOption = Annotated[Path | None, typer.Option(
    "--furnace", help="Furnace TOML file; the paper's 1080 m^3 furnace by default.", parser=given_path,
    metavar="<path>")]
PresetOption = Annotated[str, typer.Option("--preset", help="Trajectory model: improved (default) or original.")]
EffectOption = Annotated[list[str] | None, typer.Option(
    "--effect", help="Override an effect, e.g. coriolis=true, landing=surface, chute_rotation=physical. Repeatable, "
                     "once per effect.")]
JsonOption = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
StockLineOption = Annotated[float, typer.Option("--stock-line", help="Measured stock line depth [m].")]
ReferenceOption = Annotated[float | None, typer.Option(
    "--reference", help="Specified stock line [m]; the furnace file's by default.")]
OreOption = Annotated[str | None, typer.Option(
    "--ore", help="Ore matrix as chute angles from the vertical [deg] / ring counts, optionally / gear numbers, "
                  "e.g. 42,40,38,35,31/3,3,3,3,2.")]
CokeOption = Annotated[str | None, typer.Option(
    "--coke", help="Coke matrix, as --ore: angles [deg] / ring counts, optionally / gear numbers.")]
CorrectionOption = Annotated[str | None, typer.Option(
    "--correction", help="Chute-angle correction: eq12 (the paper's), path_line or ratio_profile; the furnace "
                         "file's by default.")]


def parse_effects(items: list[str] | None) -> dict:
    """``key=value`` pairs; a value is what JSON reads it as where that is a flag, a number or a text (true,
    0.8, "surface"), else its text (``null`` too, which a refusal then echoes as typed, not as None)."""
    effects = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep:
            raise BurdenError("--effect", f"expected key=value, got {shown(item)}")
        if key.strip() in effects:  # which of the two was meant is ambiguous, as with a key twice in JSON
            raise BurdenError("--effect", f"{shown(key.strip())} is given twice; give each effect once")
        effects[key.strip()] = _flag_number_or_text(text)
    return effects


def _flag_number_or_text(text: str):
    try:
        value = json.loads(text)
    except ValueError:  # not JSON, or an int of more digits than Python converts
        return text.strip()
    return value if isinstance(value, (bool, int, float, str)) else text.strip()


def make_chain(furnace: Path | None, preset: str, effects: list[str] | None, outputs=("angles",),
               numerics: dict | None = None, correction: str | None = None) -> BurdenChain:
    from burden.model import BurdenChain, Scene

    config = read_furnace(furnace)  # refused before the scene, as the command line names them
    return BurdenChain(config, Scene.build(preset, parse_effects(effects), outputs, numerics, correction))


def matrix_option(config: FurnaceConfig, ore: str | None, coke: str | None) -> ChargingMatrix:
    """The furnace file's matrix, with ``--ore`` / ``--coke`` replacing a material's gears."""
    from ..matrix import parse_notation

    return config.matrix.with_gears({name: parse_notation(text, f"--{name}", config.gears)
                                     for name, text in (("ore", ore), ("coke", coke)) if text is not None})


def output_file(path: Path | None, option: str) -> Path | None:
    """``path`` if a file can be written there, checked before any work is done; else the error."""
    from ..paths import file_problem

    if path is None:
        return None
    problem = file_problem(path)  # a folder there, a missing folder or a file for one, a loop of links...
    if problem is not None:
        raise BurdenError(option, problem)
    reason = _unwritable(path)
    if reason:
        raise BurdenError(option, f"cannot write {shown_name(path)}: {reason}")
    return path


def _unwritable(path: Path) -> str | None:
    """Why no file can be written at ``path``, in the system's words, or None.

    For a new file a nameless file is made and dropped in its folder: that sees what permission
    bits do not (a read-only mount, a kernel file system such as /sys, or root, which bypasses them).
    """
    if path.exists():
        return None if os.access(path, os.W_OK) else os.strerror(errno.EACCES)
    try:
        with tempfile.TemporaryFile(dir=path.parent):
            return None
    except OSError as exc:
        return exc.strerror or str(exc)


def output_or_stdout(value: str | None, option: str) -> str | None:
    """``value`` as given: ``-`` for standard output, else a file name checked by ``output_file``."""
    if value not in (None, "-"):
        output_file(given_path(value), option)
    return value


def plot_file(path: Path | None, option: str) -> Path | None:
    """``path`` if a figure can be drawn there: ``output_file``, and an extension matplotlib writes
    (none: PNG). matplotlib is imported only when a plot is asked for."""
    if path is not None and path.suffix:
        from ..plots import file_formats

        formats = file_formats()
        if path.suffix[1:].lower() not in formats:
            raise BurdenError(option, f"cannot draw a {shown(path.suffix, quoted=False)} file; give a file name "
                                      "ending in " + ", ".join(f".{f}" for f in formats))
    return output_file(path, option)


def program_command(value: str | None, option: str) -> list[str] | None:
    """``value`` split as a shell splits it, if its first word is a program that can be run (a path, or a
    name on ``PATH``); else the error."""
    import shlex
    import shutil

    if value is None:
        return None
    try:
        command = shlex.split(value)
    except ValueError as exc:
        raise BurdenError(option, f"cannot split {shown(value)} into words: {exc}") from None
    if not command or shutil.which(command[0]) is None:
        raise BurdenError(option, f"{shown(value)} is not a program that can be run; give the previous release's "
                                  "burden command, e.g. <its virtual environment>/bin/burden")
    return command


MAX_TIMEOUT_S = 86_400.0
"""Longest wait [s] an option of seconds takes: a day (the socket layer overflows on much larger ones)."""


def positive_seconds(value: float, option: str) -> float:
    """``value`` [s] if it is a number above 0 and at most ``MAX_TIMEOUT_S``; else the error."""
    if not 0 < value <= MAX_TIMEOUT_S:  # false for nan too
        raise BurdenError(option, f"expected seconds above 0 and at most {MAX_TIMEOUT_S:g}, got {value:g}")
    return value


def checked(check: Callable[[Any, str], Any]) -> Callable:
    """A typer callback running ``check(value, option)`` as the command line is parsed, before any work;
    its error is printed as ``fail`` prints it."""
    def callback(param: typer.CallbackParam, value):
        try:
            return check(value, param.opts[0])
        except BurdenError as exc:
            fail(exc)
    return callback


def output_option(name: str, help: str, **kwargs) -> Any:
    """A ``typer.Option`` for a file the command writes, refused at parse time if it cannot be written."""
    return typer.Option(name, help=help, callback=checked(output_file), parser=given_path, metavar="<path>",
                        **kwargs)


def plot_option(help: str, **kwargs) -> Any:
    """A ``--plot`` option: a figure file, refused at parse time if it cannot be written or its extension
    names no format matplotlib draws."""
    return typer.Option("--plot", help=help, callback=checked(plot_file), parser=given_path, metavar="<path>",
                        **kwargs)


def distinct_files(outputs: dict[str, Path | str | None], inputs: tuple[Path | None, ...] = ()):
    """Refuse an output option that names a file another output or an input names (``--plot a.png
    --csv a.png``, ``--report`` over a trace or the ``--furnace`` read): it would be replaced, after
    the work, by what the later write holds. ``-`` (standard output) is not a file."""
    taken = {os.path.realpath(path): "an input of the command" for path in inputs if path is not None}
    for option, path in outputs.items():
        if path is None or str(path) == "-":
            continue
        file = os.path.realpath(path)
        if file in taken:
            raise BurdenError(option, f"{shown_name(path)} is also {taken[file]}; give each output a file of "
                                      "its own")
        taken[file] = f"given to {option}"


@contextmanager
def writing(path: Path, option: str) -> Iterator[BinaryIO]:
    """A binary file to write the content of ``path`` into, written in full or not at all: a new file
    beside it, which replaces the file (or the file a link names, keeping its permission bits) once
    the block has ended, and is removed when it fails or is interrupted. A device, a pipe or the file
    standard output goes to (``/dev/stdout``) cannot be replaced, and is written in place.

    An ``OSError`` (what a parse-time check cannot foresee, as a full disk) becomes the option's
    error ``cannot write <path>: <why>``.
    """
    try:
        try:
            found = os.stat(path)
        except FileNotFoundError:
            found = None
        if found is not None and (not stat.S_ISREG(found.st_mode) or _standard_stream(found)):
            with open(path, "wb") as out:
                yield out
            return
        target = Path(os.path.realpath(path))
        temporary = target.with_name(f".{target.name[:64]}.{secrets.token_hex(4)}.part")
        out = os.fdopen(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), "wb")
        try:
            with out:
                yield out
            if found is not None:
                os.chmod(temporary, stat.S_IMODE(found.st_mode))
            os.replace(temporary, target)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
    except OSError as exc:
        raise BurdenError(option, f"cannot write {shown_name(path)}: {exc.strerror or exc}") from None


def _standard_stream(found: os.stat_result) -> bool:
    """Whether ``found`` is the file standard output or standard error is redirected to."""
    for fd in (1, 2):
        try:
            stream = os.fstat(fd)
        except OSError:  # closed
            continue
        if (stream.st_dev, stream.st_ino) == (found.st_dev, found.st_ino):
            return True
    return False


def write_text(path: Path, text: str, option: str):
    """Write ``text`` to ``path`` (:func:`writing`), a failure being the option's error."""
    with writing(path, option) as out:
        out.write(text.encode())


def save_figure(figure, path: Path, option: str = "--plot", dpi: int = 100):
    """Draw a matplotlib figure to ``path`` (:func:`writing`) in the format its extension names (PNG without
    one), at ``dpi`` [dots per inch]; a failure is the option's error."""
    with writing(path, option) as out:
        figure.savefig(out, format=path.suffix[1:].lower() or "png", dpi=dpi)


def gear_note(gear) -> str:
    """A gear's status and warnings for a table row (``ok``, ``ok; wall_collision``), each once
    (``at_tilt_limit`` is both)."""
    return "; ".join(dict.fromkeys([gear.status, *gear.warnings]))


def print_warnings(answer):
    """The answer's warnings as sentences below a table, so that an operator sees them."""
    for warning in answer.warnings:
        typer.echo(f"warning: {warning.message}")


def model_words(preset: str, effects) -> str:
    """``improved model``, and the effects changed from the preset as ``--effect`` gives them
    (``improved model, effects coriolis=true landing=surface``), for a table's heading."""
    from burden.model.scene import changed_effects

    changed = [f"{name}={_as_typed(value)}" for name, value in changed_effects(preset, effects).items()]
    return f"{preset} model" + (f", effects {' '.join(changed)}" if changed else "")


def _as_typed(value) -> str:
    """An effect's value as ``--effect`` takes it: ``true``, ``0.7``, ``surface``."""
    if isinstance(value, bool):
        return str(value).lower()
    return f"{value:g}" if isinstance(value, float) else str(value)


def print_json(answer: BaseModel):
    """An answer model as the service sends it."""
    typer.echo(answer.model_dump_json(indent=2, exclude_unset=True))


OPTION_OF_FIELD = [
    (re.compile(r"^stock_line$"), lambda m: "--stock-line"),
    (re.compile(r"^stock_lines(\[\d+\])?$"), lambda m: "--stock-line or --stock-lines"),  # burden correct takes both
    (re.compile(r"^reference_stock_line$"), lambda m: "--reference"),
    (re.compile(r"^(chute_angle|angles)(\[\d+\])?$"), lambda m: "--angles"),
    (re.compile(r"^material$"), lambda m: "--material"),
    (re.compile(r"^scene\.(preset|correction)$"), lambda m: f"--{m[1]}"),
    (re.compile(r"^scene\.effects(\.(\w+))?$"), lambda m: f"--effect {m[2]}" if m[2] else "--effect"),
    (re.compile(r"^numerics\.grid_cells$"), lambda m: "--cells"),
    (re.compile(r"^numerics\.warmup_charges$"), lambda m: "--warmup"),
    (re.compile(r"^matrix\.(ore|coke)\.gear_(\d+)$"), lambda m: f"--{m[1]}, gear {m[2]}"),
    (re.compile(r"^matrix\.(ore|coke)(\[(\d+)\])?(\.(\w+))?$"),
     lambda m: f"--{m[1]}" + (f", entry {int(m[3]) + 1}" if m[3] else "") + (f" ({m[5]})" if m[5] else "")),
]
"""How a command names what the model calls a field: by the option it comes from (``stock_line`` is
``--stock-line``, ``matrix.ore[0].rings`` is ``--ore, entry 1 (rings)``, ``matrix.coke.gear_4`` is
``--coke, gear 4``); a field no option gives (a furnace file's, say) keeps the model's name."""


def option_of(field: str) -> str:
    """The option that gives the model's ``field`` (:data:`OPTION_OF_FIELD`), or ``field`` itself."""
    for pattern, option in OPTION_OF_FIELD:
        found = pattern.match(field)
        if found:
            return option(found)
    return field


LISTED_PROBLEMS = 5
"""Problems of one :class:`InvalidInputs` printed a line each; the rest are counted."""


def refuse(problem: BurdenError):
    """:func:`fail` for a model command's error, the field named by its option (:func:`option_of`); each
    of several (a table's stock lines) on a line of its own, up to :data:`LISTED_PROBLEMS`."""
    lines = [f"{option_of(e.field)}: {e.reason}" for e in problem.errors[:LISTED_PROBLEMS]]
    if len(problem.errors) > LISTED_PROBLEMS:
        lines.append(f"... and {len(problem.errors) - LISTED_PROBLEMS:,} more, not listed")
    fail("\n".join(lines))


def fail(problem: Exception | str):
    """Print a domain error or a refusal (``<what>: <why>``) the way the service reports it, and exit with
    status 2. Its characters a terminal would act on are escaped (:func:`printable`), its line ends
    kept: a message may echo a name or a path as typed, and quote a program's log line by line."""
    lines = str(problem).split("\n")
    typer.echo("error: " + "\n".join(map(printable, lines)), err=True)
    raise typer.Exit(2)


class StandardOutput:
    """``sys.stdout`` for a ``burden`` process: a write that fails (a full disk; any write when the process
    was started with standard output closed, which click would drop silently) raises the error of
    ``standard output``, not a traceback, and so does every write after it (click's probes of the stream
    swallow the first). A broken pipe (the reader went away: ``| head -1``) sets ``reader_gone`` and is
    left to typer, which ends the command; what is still buffered goes nowhere."""

    def __init__(self, stream):
        self.stream = stream
        self.reader_gone = False
        self.failed = None if stream is not None else BurdenError(
            "standard output", "it is closed; redirect it (> file, or > /dev/null) instead")

    def write(self, text: str) -> int:
        if self.failed:
            raise self.failed
        return self._do(self.stream.write, text)

    def flush(self):
        if not self.failed:  # what failed to be written is lost: the exit's own flush must not fail again
            self._do(self.stream.flush)

    def _do(self, call, *args):
        try:
            return call(*args)
        except OSError as exc:
            os.dup2(os.open(os.devnull, os.O_WRONLY), self.stream.fileno())  # drops what is still buffered
            if exc.errno == errno.EPIPE:
                self.reader_gone = True
                raise
            self.failed = BurdenError("standard output", f"cannot write: {exc.strerror or exc}")
            raise self.failed from None

    def __getattr__(self, name):
        return getattr(self.stream, name)

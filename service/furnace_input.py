"""The furnace file given to a command (``--furnace``) or to ``burden serve`` (``--furnace`` or
``BURDEN_FURNACE_FILE``), read with its problems named by the option the user typed, not by the
model's field ``furnace_file``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from burden.model.errors import InvalidInput, shown_name

from .paths import input_problem

if TYPE_CHECKING:
    from burden.model import FurnaceConfig

FURNACE_SETTING = "--furnace or BURDEN_FURNACE_FILE"


def read_furnace(path: Path | None, setting: str | None = None) -> FurnaceConfig:
    """The furnace of the file at ``path``, the paper's 1080 m^3 furnace without one.

    A path that is no file to read (:func:`~burden.service.paths.input_problem`: missing, out of
    reach, a folder, a device, a named pipe) or a file the model refuses is ``--furnace``'s
    :class:`~burden.model.errors.InvalidInput`, ending in ``(setting)`` where one is given.
    """
    from burden.model import default_furnace, load_furnace

    if path is None:
        return default_furnace()
    problem = input_problem(path, shown_name(path))
    if problem is None:
        try:
            return load_furnace(path)
        except InvalidInput as exc:  # every refusal of load_furnace, named furnace_file
            problem = exc.reason
    raise InvalidInput("--furnace", f"{problem} ({setting})" if setting else problem)

"""Domain errors of the burden model.

Every error names the input it is about (``field``) and says why it is refused, so that the
service can turn it into an answer that a control system or an operator can act on without
rewording it.
"""

from __future__ import annotations

import math
import numbers
import os
import sys
from collections.abc import Iterable

ECHO_LIMIT = 40
"""Characters of a value a message echoes; a longer one is cut there (a 60,000-character value is
not written back in full)."""
NAME_ECHO_LIMIT = 200
"""Characters of a name (a furnace's, a material's, a file's path) a message or a table echoes: a path a
few folders deep is shown whole."""


def printable(text: str) -> str:
    """``text`` with each character a terminal would act on (ESC, ``\\r``, a backspace, DEL, a tab or a
    line end) written as ``repr`` writes it (``\\x1b``), so that echoing it cannot clear the screen or
    overwrite a line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def shown(value, quoted: bool = True, limit: int = ECHO_LIMIT) -> str:
    """How a message or a table echoes a value the user gave: its ``repr`` (a text without quotes when
    ``quoted`` is false, escaped as :func:`printable` escapes it), cut to its first ``limit`` characters,
    then an ellipsis and its length, when it is longer."""
    text = value if isinstance(value, str) else repr(value)
    head = text[:limit]
    echo = repr(head) if quoted and isinstance(value, str) else printable(head)
    return echo if len(text) <= limit else f"{echo}... ({len(text):,} characters)"


def shown_name(name) -> str:
    """How a message or a table echoes a name or a file's path (:func:`shown`): as typed, without quotes,
    up to :data:`NAME_ECHO_LIMIT` characters."""
    return shown(os.fspath(name) if isinstance(name, os.PathLike) else name, quoted=False, limit=NAME_ECHO_LIMIT)


class BurdenError(ValueError):
    """Base class: a request the model cannot answer, with the field it concerns."""

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")

    @property
    def errors(self) -> tuple[BurdenError, ...]:
        """The errors this one stands for, each with its field: itself, or those of :class:`InvalidInputs`."""
        return (self,)


class InvalidInput(BurdenError):
    """An input outside the range the model is defined on."""


class InvalidInputs(InvalidInput):
    """Several inputs of one call refused together (a table's stock lines): ``errors``, each an
    :class:`InvalidInput`. The first gives this error its field and reason, so that a caller that reads
    one error reads the first."""

    def __init__(self, errors: Iterable[InvalidInput]):
        self._each = tuple(errors)
        super().__init__(self._each[0].field, self._each[0].reason)

    @property
    def errors(self) -> tuple[InvalidInput, ...]:
        return self._each


class UnknownName(BurdenError):
    """A keyword (material, preset, effect, sub-model, output) that is not known."""

    def __init__(self, field: str, name: object, valid: Iterable[str]):
        self.valid = tuple(sorted(valid))
        listed = ", ".join(map(shown_name, self.valid))  # a furnace file's name of a material may be long
        super().__init__(field, f"unknown value {shown(name)}; valid values are {listed}")


class PhysicallyImpossible(BurdenError):
    """The request is well formed but the physics forbids it (a buried tip, a stalled stream)."""


TOO_LARGE_FOR_A_FLOAT = f"too large for a float (at most about {sys.float_info.max:.1e} in magnitude)"
"""Why an int cannot be taken as a number [any unit]: ``float()`` overflows."""


def is_number(value) -> bool:
    """A finite real number (numpy's too), not a bool (which Python counts as an int), nor an int
    too large for a float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def is_integer(value) -> bool:
    """An int (numpy's too), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def choose(table: dict, name: str, field: str):
    """Look ``name`` up in a dispatch table, or raise an error that lists the valid names."""
    try:
        return table[name]
    except (KeyError, TypeError):
        raise UnknownName(field, name, table) from None

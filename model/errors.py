"""Domain errors of the burden model.

Every error names the input it is about (``field``) and says why it is refused, so that the
service can turn it into an answer that a control system or an operator can act on without
rewording it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


class BurdenError(ValueError):
    """Base class: a request the model cannot answer, with the field it concerns."""

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class InvalidInput(BurdenError):
    """An input outside the range the model is defined on."""


class UnknownName(BurdenError):
    """A keyword (material, preset, effect, sub-model, output) that is not known."""

    def __init__(self, field: str, name: object, valid: Iterable[str]):
        self.valid = tuple(sorted(valid))
        super().__init__(field, f"unknown value {name!r}; valid values are {', '.join(self.valid)}")


class PhysicallyImpossible(BurdenError):
    """The request is well formed but the physics forbids it (a buried tip, a stalled stream)."""


def is_number(value) -> bool:
    """A finite int or float, not a bool (which Python counts as an int)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def choose(table: dict, name: str, field: str):
    """Look ``name`` up in a dispatch table, or raise an error that lists the valid names."""
    try:
        return table[name]
    except (KeyError, TypeError):
        raise UnknownName(field, name, table) from None

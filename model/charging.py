"""Charging matrices: gears, their chute angles and ring counts (paper Sect. 3.4).

A matrix such as ``O(42,40,38,35,31 / 3,3,3,3,2)`` lists, for one material, the chute angle of
each gear (superscripts) and how many chute revolutions, hence rings, are charged at it
(subscripts). The gears are charged in the order listed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import InvalidInput


@dataclass(frozen=True)
class Gear:
    """One gear of a charging matrix.

    Parameters
    ----------
    number : int
        The gear's label (9 is the outermost in the paper's matrices).
    chute_angle : float [rad]
    rings : int
        Chute revolutions at this gear.
    """

    number: int
    chute_angle: float
    rings: int


@dataclass(frozen=True)
class ChargingMatrix:
    """Gears per material, in charging order, and the order the materials are charged in."""

    gears: Mapping[str, tuple[Gear, ...]]
    sequence: tuple[str, ...] = ("coke", "ore")

    def __post_init__(self):
        if not self.gears:
            raise InvalidInput("matrix", "must name at least one material")
        for material, gears in self.gears.items():
            check_gears(gears, f"matrix.{material}")
        missing = [m for m in self.sequence if m not in self.gears]
        if missing or len(set(self.sequence)) != len(self.sequence):
            raise InvalidInput("matrix.sequence", f"must list each material of the matrix once; "
                                                  f"not in the matrix: {', '.join(missing) or 'none'}")

    def rows(self):
        """``(material, gear)`` pairs in charging order."""
        return [(m, g) for m in self.sequence for g in self.gears[m]]

    def total_rings(self, material: str) -> int:
        return sum(g.rings for g in self.gears[material])


def check_gears(gears, field: str):
    """Refuse an empty gear list, repeated gear numbers, bad ring counts or angles."""
    if not gears:
        raise InvalidInput(field, "must hold at least one gear")
    numbers = [g.number for g in gears]
    if len(set(numbers)) != len(numbers):
        raise InvalidInput(field, f"repeats a gear number: {numbers}")
    for i, g in enumerate(gears):
        if not (isinstance(g.rings, (int, np.integer)) and 1 <= g.rings <= 100):
            raise InvalidInput(f"{field}[{i}].rings", f"must be an integer in [1, 100], got {g.rings!r}")
        if not (np.isfinite(g.chute_angle) and 0 <= g.chute_angle <= np.pi / 2):
            raise InvalidInput(f"{field}[{i}].angle", "must lie in [0, 90] deg")


def ring_angles(gears, angles=None):
    """Chute angle [rad] of every ring of a batch, in charging order.

    ``angles`` overrides the gears' nominal angles, one per gear (the corrected angles).
    """
    per_gear = np.array([g.chute_angle for g in gears]) if angles is None else np.asarray(angles, float)
    return np.repeat(per_gear, [g.rings for g in gears])

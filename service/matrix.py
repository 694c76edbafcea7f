"""Charging-matrix rows between the wire and the model: degrees outside, radians inside.

The one place where a gear row ``{gear, angle_deg, rings}`` (requests, answers, the furnace
document, trace files) becomes the model's :class:`burden.model.charging.Gear` and back, and
where the paper's matrix notation ``angles/rings[/gears]`` (the CLI's ``--ore``, a trace's
``matrix`` column) is read.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

from burden.model.charging import Gear
from burden.model.errors import InvalidInput, shown
from burden.model.plausible import radians_slip

ECHO_DIGITS = 9
"""Angles [deg] and other values given back after a unit conversion or a sum are rounded to this many
decimals: 30 stays 30, never 29.999999999999996, and 1.7 + 12.6 m is 14.3, not 14.299999999999999."""


def check_degrees(angles_deg: Sequence[float], field: str):
    """Refuse chute angles that look like radians (:func:`burden.model.plausible.radians_slip`)."""
    reason = radians_slip(angles_deg)
    if reason:
        raise InvalidInput(field, reason)


def to_gears(rows: Iterable, field: str = "matrix") -> tuple[Gear, ...]:
    """Wire rows (mappings, or objects with ``gear``, ``angle_deg`` and ``rings``) as the model's gears."""
    values = []
    for row in rows:
        get = row.get if isinstance(row, Mapping) else lambda name, row=row: getattr(row, name)
        values.append((int(get("gear")), float(get("angle_deg")), int(get("rings"))))
    check_degrees([a for _, a, _ in values], field)
    return tuple(Gear(n, math.radians(a), r) for n, a, r in values)


def echo_degrees(angle: float) -> float:
    """``angle`` [rad] in degrees as a person wrote it (see :data:`ECHO_DIGITS`)."""
    return round(math.degrees(angle), ECHO_DIGITS)


def to_rows(gears: Iterable[Gear]) -> list[dict]:
    """The model's gears as wire rows, angles in degrees."""
    return [{"gear": g.number, "angle_deg": echo_degrees(g.chute_angle), "rings": g.rings} for g in gears]


def parse_angles(text: str, field: str = "--angles") -> list[float]:
    """Comma-separated degrees from the vertical, in [0, 90] deg, as radians; refused where they look like
    radians (:func:`check_degrees`)."""
    values = _degrees(text, field)
    outside = next((i for i, v in enumerate(values) if not 0.0 <= v <= 90.0), None)
    if outside is not None:
        raise InvalidInput(field, f"angle {outside + 1} is {values[outside]:g} deg; chute angles from the vertical "
                                  "lie in [0, 90] deg")
    return _radians(values, field)


def _radians(degrees: list[float], field: str) -> list[float]:
    check_degrees(degrees, field)
    return [math.radians(v) for v in degrees]


def _degrees(text: str, field: str) -> list[float]:
    """Comma-separated finite numbers [deg], each entry given."""
    entries = [v.strip() for v in text.split(",")]
    if not any(entries):
        raise InvalidInput(field, "expected at least one angle in degrees")
    if "" in entries:  # a typo, or an angle left out: either way not what was meant
        raise InvalidInput(field, f"angle {entries.index('') + 1} is empty: give one number of degrees between "
                                  "each pair of commas")
    try:
        values = [float(v) for v in entries]
    except ValueError:
        raise InvalidInput(field, f"expected comma-separated numbers of degrees, got {shown(text)}") from None
    infinite = next((i for i, v in enumerate(values) if not math.isfinite(v)), None)
    if infinite is not None:
        raise InvalidInput(field, f"angle {infinite + 1} is {values[infinite]:g}; give finite angles in degrees")
    return values


def parse_notation(text: str, field: str, gears: Sequence[int]) -> tuple[Gear, ...]:
    """The paper's notation ``angles/rings[/gears]``, e.g. ``42,40,38,35,31/3,3,3,3,2``.

    Without a third part the gears are the furnace's own, ``gears`` (outermost first), from the
    outermost down.
    """
    parts = text.split("/")
    if len(parts) not in (2, 3):
        raise InvalidInput(field, "expected angles/rings[/gears], e.g. 42,40,38/3,3,2")
    angles = _radians(_degrees(parts[0], field), field)  # the gears' checks name one outside the tilt range
    rings = _integers(parts[1], field, "rings")
    numbers = _integers(parts[2], field, "gear") if len(parts) == 3 else list(gears[:len(angles)])
    if len(parts) == 2 and len(angles) > len(gears):
        raise InvalidInput(field, f"{len(angles)} angles, but the furnace has {len(gears)} gears {list(gears)}")
    if not len(angles) == len(rings) == len(numbers):
        raise InvalidInput(field, f"{len(angles)} angles, {len(rings)} ring counts and {len(numbers)} gears")
    return tuple(Gear(n, a, r) for n, a, r in zip(numbers, angles, rings))


def _integers(text: str, field: str, what: str) -> list[int]:
    """Comma-separated integers of the notation's part ``what`` (``rings``, ``gear``), each refused by its entry."""
    values = []
    for i, entry in enumerate(text.split(","), 1):
        try:
            values.append(int(entry))
        except ValueError:
            raise InvalidInput(f"{field}, entry {i} ({what})", f"must be an integer, got {shown(entry.strip())}") \
                from None
    return values

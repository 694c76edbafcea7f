"""Plausible ranges of a furnace file's values, kept as data, with the unit slips they catch.

A value outside its range is refused with the range and, where another unit would put it inside
(9000 "m" that are mm, 0.73 "deg" that are rad), the likely slip. The ranges are deliberately
wide: they hold every blast furnace and charging practice we know of, from small charcoal
furnaces to 5,500 m^3 ones, and catch values that are wrong by a unit, not by a design choice.
docs/model.md, "Plausible inputs", lists them with their reasons.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

SLIPS = {
    "m": (("mm", 1e-3), ("cm", 1e-2)),
    "mm": (("m", 1e3), ("cm", 10.0)),
    "deg": (("rad", 180.0 / math.pi),),
    "rpm": (("rad/s", 60.0 / (2.0 * math.pi)), ("rev/s", 60.0)),
    "kg": (("t", 1e3), ("g", 1e-3)),
    "kg/m^3": (("t/m^3", 1e3), ("g/cm^3", 1e3)),
    "fraction": (("%", 0.01),),
    "m/s^2": (),
    "-": (),
    "m/s": (),
    "m/s/deg": (),
    "m/s/mm": (),
    "1/deg": (),
}
"""For each unit, the units a value is likely to have been typed in, and the factor to this one."""


@dataclass(frozen=True)
class Plausible:
    """A plausible range ``[low, high]`` in ``unit``, and why."""

    low: float
    high: float
    unit: str
    why: str
    from_horizontal: bool = False
    """An angle from the horizontal, often measured from the vertical by mistake."""

    def problem(self, value: float) -> str | None:
        """Why ``value`` is implausible, with the likely slip; None when it is plausible."""
        if self.low <= value <= self.high:
            return None
        reason = f"{value:g} {self.unit} lies outside the plausible {self.low:g}-{self.high:g} {self.unit} ({self.why})"
        if self.from_horizontal and self.low <= 90.0 - value <= self.high:
            return f"{reason}: measured from the vertical? From the horizontal it is {90.0 - value:g} deg"
        readings: dict[float, list[str]] = {}  # units of the same factor read alike (t/m^3, g/cm^3)
        for unit, factor in SLIPS[self.unit]:
            if self.low <= value * factor <= self.high:
                readings.setdefault(value * factor, []).append(unit)
        if not readings:
            return reason
        units = " or ".join(unit for alike in readings.values() for unit in alike)
        read = ", ".join(f"{value:g} {' or '.join(alike)} is {converted:g} {self.unit}"
                         for converted, alike in readings.items())
        return f"{reason}: did you mean {units}? {read}"


RANGES = {
    "gravity_m_s2": Plausible(9.7, 9.9, "m/s^2", "the Earth's surface"),
    "geometry.throat_diameter_m": Plausible(2.0, 15.0, "m", "throats of 100-5,500 m^3 furnaces"),
    "geometry.throat_height_m": Plausible(0.5, 5.0, "m", "the vertical throat below the zero stock line"),
    "geometry.stack_angle_deg": Plausible(75.0, 90.0, "deg", "from the horizontal: stack walls widen by 0-15 deg",
                                          from_horizontal=True),
    "geometry.stack_height_m": Plausible(5.0, 30.0, "m", "upper stack heights"),
    "geometry.stock_rod_radius_m": Plausible(0.0, 7.5, "m", "inside the throat"),
    "chute.length_m": Plausible(1.0, 6.0, "m", "rotating chutes"),
    "chute.offset_m": Plausible(0.0, 2.0, "m", "from the chute's axis line to its working surface"),
    "chute.tip_clearance_m": Plausible(0.0, 2.0, "m", "a vertical chute's tip above the zero stock line"),
    "chute.valve_height_m": Plausible(1.0, 12.0, "m", "throttle valve above the suspension point"),
    "chute.speed_rpm": Plausible(2.0, 20.0, "rpm", "chute rotation speeds"),
    "chute.tilt_range_deg": Plausible(0.0, 75.0, "deg", "from the vertical"),
    "feeder.throttle_opening_deg": Plausible(5.0, 90.0, "deg", "a throttle valve's travel"),
    "feeder.pipe_diameter_mm": Plausible(200.0, 1500.0, "mm", "feeding pipes"),
    "charging.reference_stock_line_m": Plausible(0.0, 4.0, "m", "specified stock lines"),
    "charging.stock_line_range_m": Plausible(-1.0, 10.0, "m", "operating stock lines"),
    "charging.batch_mass_kg.*": Plausible(500.0, 300_000.0, "kg", "ore and coke batches"),
    "charging.batch_mass_band": Plausible(0.01, 100.0, "-", "times the nominal batch"),
    "layers.memory_depth_m": Plausible(1.0, 40.0, "m", "below the zero stock line"),
    "materials.*.friction": Plausible(0.05, 1.5, "-", "burden on a chute's liner"),
    "materials.*.bulk_density_kg_m3": Plausible(300.0, 5000.0, "kg/m^3", "coke about 500, ore about 1,800-2,200"),
    "materials.*.initial_velocity.intercept_m_s": Plausible(-5.0, 10.0, "m/s", "Eqs. 5-7"),
    "materials.*.initial_velocity.per_opening_m_s_deg": Plausible(-0.2, 0.2, "m/s/deg", "Eqs. 5-7"),
    "materials.*.initial_velocity.per_diameter_m_s_mm": Plausible(-0.02, 0.02, "m/s/mm", "Eqs. 5-7"),
    "materials.*.attenuation.intercept": Plausible(0.0, 1.5, "-", "Eqs. 9-11"),
    "materials.*.attenuation.per_deg": Plausible(-0.1, 0.1, "1/deg", "Eqs. 9-11"),
    "materials.*.attenuation.fit_range_deg": Plausible(0.0, 90.0, "deg", "from the vertical"),
    "materials.*.blend.*": Plausible(0.0, 1.0, "fraction", "mass fractions of the blend"),
    "materials.*.repose.inner_deg": Plausible(10.0, 50.0, "deg", "repose angles of ore and coke"),
    "materials.*.repose.outer_intercept_deg": Plausible(5.0, 50.0, "deg", "repose angles of ore and coke"),
    "materials.*.repose.outer_per_chute": Plausible(-1.0, 1.0, "-", "deg of repose per deg of chute"),
    "charging.*[].angle_deg": Plausible(0.0, 90.0, "deg", "chute angles from the vertical"),
}
"""Plausible range of every number of a furnace file, by its dotted path: ``*`` stands for any name,
``[]`` for any list index."""

RADIANS_BELOW = 1.6
"""Chute angles [deg] that are all below this (about 91.7 deg in radians), and not every one 0 (a
vertical chute in either unit), were typed in radians."""


def radians_slip(angles_deg) -> str | None:
    """Why chute angles [deg] all below :data:`RADIANS_BELOW` look like radians; None when they do not."""
    if any(angles_deg) and all(abs(a) < RADIANS_BELOW for a in angles_deg):
        first = next(a for a in angles_deg if a)
        return (f"every angle is below {RADIANS_BELOW:g} deg: angles are in degrees from the vertical, and these "
                f"look like radians ({first:g} rad is {math.degrees(first):.1f} deg)")
    return None


GEAR_LABELS = range(0, 100)
"""The labels a chute's gears may have (``chute.gears`` of a furnace file, a matrix row's ``gear`` in the
REST API): two digits, where a chute has a dozen positions or so (9 is the outermost in the paper)."""


def _pattern(path: str) -> re.Pattern:
    return re.compile(re.escape(path).replace(r"\*", r"[^.\[\]]+").replace(r"\[\]", r"\[\d+\]") + "$")


_PATTERNS = [(_pattern(path), r) for path, r in RANGES.items()]


def plausible_range(path: str) -> Plausible | None:
    """The range of the key at ``path`` (e.g. ``materials.coke.friction``), if it has one."""
    return next((r for pattern, r in _PATTERNS if pattern.match(path)), None)

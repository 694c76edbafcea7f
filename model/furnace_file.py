"""A plant's furnace described in a TOML file: geometry, chute, feeder, materials, charging.

Units are part of the key names (``stack_angle_deg``, ``speed_rpm``); the loader converts them to
SI. Every key is checked, and every problem of a file is reported at once
(:class:`FurnaceFileInvalid`): an unknown or misspelt key names the nearest known one, a missing
key says so, and a number outside its plausible range (:mod:`burden.model.plausible`) gives the
range and the likely unit slip.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
import tomllib
import unicodedata
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .charging import ChargingMatrix, Gear, amount, check_mass, kilograms
from .correction import CORRECTIONS
from .errors import TOO_LARGE_FOR_A_FLOAT, BurdenError, InvalidInput, choose, shown, shown_name
from .furnace import Chute, Feeder, Furnace
from .materials import AttenuationFit, InitialVelocityFit, Material, ReposeAngles, blend
from .plausible import GEAR_LABELS, SLIPS, plausible_range, radians_slip

DEFAULT_FURNACE = "furnace_1080.toml"
SLIP_MARGIN = 1.5
"""A stock line past this many times the operating range's deepest end gets a unit hint
(:meth:`FurnaceConfig.stock_line_slip`)."""
FILE_KEYS = {
    "throat_radius": "geometry.throat_diameter_m", "throat_height": "geometry.throat_height_m",
    "stack_angle": "geometry.stack_angle_deg", "stack_height": "geometry.stack_height_m",
    "stock_rod_radius": "geometry.stock_rod_radius_m", "gravity": "gravity_m_s2",
    "chute.length": "chute.length_m", "chute.offset": "chute.offset_m",
    "chute.tip_clearance": "chute.tip_clearance_m", "chute.valve_height": "chute.valve_height_m",
    "chute.rotation_speed": "chute.speed_rpm", "feeder.throttle_opening": "feeder.throttle_opening_deg",
    "feeder.pipe_diameter": "feeder.pipe_diameter_mm",
}
"""The furnace file's key of each field the geometry checks (they name the model's fields)."""


class FurnaceFileInvalid(InvalidInput):
    """Every problem of a furnace file; ``problems`` holds ``(key, reason)`` pairs."""

    def __init__(self, problems: Sequence[tuple[str, str]]):
        self.problems = tuple(problems)
        listed = "; ".join(f"{shown_name(key)}: {reason}" for key, reason in self.problems)
        super().__init__("furnace_file", f"{len(self.problems)} problem(s): {listed}")


@dataclass(frozen=True)
class FurnaceConfig:
    """Everything the model knows about one furnace.

    Attributes
    ----------
    name : str
    furnace : Furnace
    materials : Mapping[str, Material]
    matrix : ChargingMatrix
        The nominal charging matrix, set for ``reference_stock_line``.
    batch_mass : Mapping[str, float] [kg]
        The nominal batch of each material charged.
    reference_stock_line : float [m]
    memory_depth : float [m]
        Layers wholly below this depth are summarised, so that memory stays bounded.
    gears : tuple of int
        The chute's gears, outermost first.
    tilt_range : tuple of float [rad]
        The chute's mechanical tilt range, from the vertical.
    stock_line_range : tuple of float [m]
        The furnace's plausible operating stock lines: corrections and charges outside are refused.
    batch_mass_band : tuple of float [-]
        A charged batch must lie within these multiples of the material's nominal batch.
    correction : str
        The chute-angle correction a scene uses when it names none (one of
        :data:`burden.model.correction.CORRECTIONS`; ``eq12``, the paper's, when the file names none).
    """

    name: str
    furnace: Furnace
    materials: Mapping[str, Material]
    matrix: ChargingMatrix
    batch_mass: Mapping[str, float]
    reference_stock_line: float
    memory_depth: float
    gears: tuple[int, ...]
    tilt_range: tuple[float, float]
    stock_line_range: tuple[float, float]
    batch_mass_band: tuple[float, float]
    correction: str = "eq12"

    def material(self, name: str) -> Material:
        return choose(self.materials, name, "material")

    def check_matrix(self, matrix: ChargingMatrix):
        """Refuse a material this furnace does not know, a gear it does not have and a nominal angle
        outside the chute's tilt range, naming the row."""
        low, high = self.tilt_range
        for material, gears in matrix.gears.items():
            self.material(material)
            for i, gear in enumerate(gears):
                if gear.number not in self.gears:
                    raise InvalidInput(f"matrix.{material}[{i}].gear", f"gear {shown(gear.number)} is not one of this "
                                                                       f"furnace's gears {list(self.gears)}")
                if not low <= gear.chute_angle <= high:
                    raise InvalidInput(f"matrix.{material}[{i}].angle",
                                       f"{math.degrees(gear.chute_angle):g} deg lies outside the chute's tilt range "
                                       f"{math.degrees(low):g}-{math.degrees(high):g} deg")

    def in_operating_range(self, depth):
        """Whether a stock line [m] (or each of an array of them) lies in the furnace's plausible operating
        range; a NaN does not."""
        low, high = self.stock_line_range
        return (low <= depth) & (depth <= high)

    def check_operating_stock_line(self, depth: float, name: str = "stock_line"):
        """Refuse a stock line [m] outside the furnace's plausible operating range, with the likely slip."""
        if self.in_operating_range(depth):
            return
        low, high = self.stock_line_range
        raise InvalidInput(name, f"{depth:.10g} m lies outside this furnace's operating stock lines {low:g}-{high:g} m "
                                 f"(furnace file: charging.stock_line_range_m){self.stock_line_slip(depth)}")

    def stock_line_slip(self, depth: float, deep_end: float | None = None) -> str:
        """``"; did you mean 1.4 m?"`` for a stock line [m] typed in dm, cm or mm: one well past the
        range checked (by :data:`SLIP_MARGIN` times ``deep_end`` [m], the operating range's upper end
        by default) that fits the operating range divided by 10, 100 or 1000; ``""`` otherwise (a
        stock line just past the range is more likely meant)."""
        low, high = self.stock_line_range
        if not depth > SLIP_MARGIN * (high if deep_end is None else deep_end):  # NaN too
            return ""
        slip = next((depth / f for f in (10.0, 100.0, 1000.0) if low <= depth / f <= high), None)
        return "" if slip is None else f"; did you mean {slip:g} m?"

    def check_batch_mass(self, material: str, mass: float, name: str):
        """Refuse a batch [kg] that is not a positive finite mass or, for a material with a nominal batch,
        lies outside :attr:`batch_mass_band` times it."""
        check_mass(mass, name)
        nominal = self.batch_mass.get(material)
        if nominal is None:
            return
        low, high = (nominal * b for b in self.batch_mass_band)
        if low <= mass <= high:
            return
        band = f"{self.batch_mass_band[0]:g}-{self.batch_mass_band[1]:g}"
        reason = (f"{kilograms(mass)} of {material} lies outside {band} times the furnace file's nominal "
                  f"{kilograms(nominal)} batch ({amount(low)}-{kilograms(high)})")
        raise InvalidInput(name, reason + _mass_slip(mass, low, high))


def _mass_slip(mass: float, low: float, high: float) -> str:
    """The end of a refused batch's reason: the mass [kg] read in a unit it is likely typed in
    (:data:`~burden.model.plausible.SLIPS`: tonnes, grams) where that fits the band ``low``-``high`` [kg],
    or that the mass is in kg."""
    for unit, factor in SLIPS["kg"]:
        in_kg = mass * factor
        if low <= in_kg <= high:
            return f"; did you mean {unit}? The mass is in kg: {amount(mass)} {unit} is {kilograms(in_kg)}"
    return "; the mass is in kg"


def default_furnace() -> FurnaceConfig:
    """The paper's 1080 m^3 furnace (Table 6 and Sect. 3.4; docs/model.md, "The default furnace and its
    assumptions")."""
    return load_furnace(resources.files("burden.model.data").joinpath(DEFAULT_FURNACE))


def load_furnace(path) -> FurnaceConfig:
    """Read a furnace file; raise :class:`FurnaceFileInvalid` with every problem, or
    :class:`InvalidInput` when it cannot be read at all."""
    named = shown_name(path)
    try:
        text = (path if hasattr(path, "read_text") else Path(path)).read_text(encoding="utf-8-sig")  # BOM or not
        data = tomllib.loads(text)
    except UnicodeDecodeError as exc:
        raise InvalidInput("furnace_file", f"cannot read {named}: not UTF-8 text ({exc.reason} at byte "
                                           f"{exc.start}); a furnace file is TOML, which is UTF-8") from None
    except OSError as exc:
        raise InvalidInput("furnace_file", f"cannot read {named}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        hint = "; a furnace file is TOML (key = value, [tables]), not JSON" if text.lstrip().startswith("{") else ""
        raise InvalidInput("furnace_file", f"cannot read {named}: {exc}{hint}") from None
    except ValueError:  # not a TOMLDecodeError: Python's limit on the digits of a decimal int
        raise InvalidInput("furnace_file", f"cannot read {named}: it holds an integer of more than "
                                           f"{sys.get_int_max_str_digits():,} digits") from None
    except RecursionError:  # tomllib reads a nested array or inline table by recursion
        raise InvalidInput("furnace_file", f"cannot read {named}: its arrays or tables nest too deep to read; a "
                                           "furnace file nests a few levels") from None
    return parse_furnace(data)


def parse_furnace(data: Mapping) -> FurnaceConfig:
    """Build a :class:`FurnaceConfig` from the parsed TOML tables, or report every problem."""
    problems: list[tuple[str, str]] = []
    top = _Table(data, "", problems)
    geometry, chute, feeder = top.table("geometry"), top.table("chute"), top.table("feeder")
    values = {
        "gravity": top.number("gravity_m_s2", 9.81),
        "throat_radius": geometry.number("throat_diameter_m") / 2.0,
        "throat_height": geometry.number("throat_height_m"),
        "stack_angle": np.radians(geometry.number("stack_angle_deg")),
        "stack_height": geometry.number("stack_height_m"),
        "stock_rod_radius": geometry.number("stock_rod_radius_m"),
        "chute": {"length": chute.number("length_m"), "offset": chute.number("offset_m"),
                  "tip_clearance": chute.number("tip_clearance_m"), "valve_height": chute.number("valve_height_m"),
                  "rotation_speed": 2.0 * np.pi * chute.number("speed_rpm") / 60.0},
        "feeder": {"throttle_opening": np.radians(feeder.number("throttle_opening_deg")),
                   "pipe_diameter": feeder.number("pipe_diameter_mm") / 1000.0},
    }
    gears = tuple(chute.labels("gears", GEAR_LABELS))
    tilt = tuple(np.radians(chute.angle_interval("tilt_range_deg")))
    for table in (geometry, chute, feeder):
        table.done()
    materials = _materials(top.table("materials"), problems)
    charging = top.table("charging")
    sequence = charging.take("sequence", list)
    if sequence is not None and (not sequence or not all(isinstance(m, str) for m in sequence)
                                 or len(set(sequence)) != len(sequence)):
        problems.append(("charging.sequence", (f"must name each material charged once, e.g. ['coke', 'ore'], got "
                                               f"{shown(sequence)}")))
    sequence = tuple(dict.fromkeys(m for m in sequence or () if isinstance(m, str)))
    rows = {m: _gear_rows(charging.take(m, list) or [], f"charging.{m}", problems) for m in sequence}
    masses = charging.table("batch_mass_kg")
    batch_mass = {m: masses.number(m) for m in sequence}
    masses.done()
    reference = charging.number("reference_stock_line_m")
    stock_lines = tuple(charging.interval("stock_line_range_m"))
    band = tuple(charging.interval("batch_mass_band"))
    correction = charging.name("correction", CORRECTIONS, "eq12")
    charging.done()
    layers = top.table("layers")
    memory_depth = layers.number("memory_depth_m")
    layers.done()
    name = top.take("name", str)
    _check_plain_text("name", name, problems)
    top.done()
    if problems:
        raise FurnaceFileInvalid(problems)

    def built(make: Callable, key_of=lambda field: field):
        try:
            return make()
        except BurdenError as exc:
            problems.append((key_of(exc.field), exc.reason))

    furnace = built(lambda: Furnace(**{k: v for k, v in values.items() if k not in ("chute", "feeder")},
                                    chute=Chute(**values["chute"]), feeder=Feeder(**values["feeder"])),
                    lambda field: FILE_KEYS.get(field, field))
    for m in sequence:
        built(lambda m=m: choose(materials, m, "charging.sequence"))
    matrix = built(lambda: ChargingMatrix(rows, sequence), _charging_key)
    if furnace is not None:
        if not furnace.chute.suspension_depth < reference <= furnace.bottom_depth:
            problems.append(("charging.reference_stock_line_m", ("must lie between the chute's suspension point and "
                                                                 "the stack bottom")))
        if not reference < memory_depth <= furnace.bottom_depth:
            problems.append(("layers.memory_depth_m", ("must lie below the reference stock line and no deeper than "
                                                       "the stack bottom")))
    if problems:
        raise FurnaceFileInvalid(problems)
    config = FurnaceConfig(name, furnace, materials, matrix, batch_mass, reference, memory_depth, gears, tilt,
                           stock_lines, band, correction)
    built(lambda: config.check_matrix(matrix), _charging_key)
    if not stock_lines[0] <= reference <= stock_lines[1]:
        problems.append(("charging.reference_stock_line_m", "must lie inside charging.stock_line_range_m"))
    if problems:
        raise FurnaceFileInvalid(problems)
    return config


def _charging_key(field: str) -> str:
    """The furnace file's key of a field of the matrix as the model names it: ``matrix.ore[1].angle`` is
    ``charging.ore[1].angle_deg``."""
    return re.sub(r"\.angle$", ".angle_deg", re.sub(r"^matrix\b", "charging", field))


def _materials(table: _Table, problems: list) -> dict[str, Material]:
    """Plain materials first, then blends of them."""
    specs = {name: table.table(name) for name in list(table.keys())}
    table.done()
    materials, refused = {}, set()
    for name, spec in sorted(specs.items(), key=lambda item: "blend" in item[1].data):
        found = len(problems)
        _check_plain_text(spec.path, name, problems)
        make = _blend(name, spec, materials) if "blend" in spec.data else _material(name, spec)
        spec.done()
        # A material with problems of its own, or a blend of one, would only repeat them when built.
        if len(problems) > found or refused & set(spec.data.get("blend", {})):
            refused.add(name)
            continue
        try:
            materials[name] = make()
        except BurdenError as exc:
            problems.append((exc.field, exc.reason))
            refused.add(name)
    return materials


def _check_plain_text(key: str, name: str | None, problems: list):
    """Refuse a name holding a control character, which a terminal would act on as the name is printed (an
    ESC that clears the screen, a carriage return that overwrites the line): tables, messages and figures
    show the name."""
    control = next((c for c in name or "" if unicodedata.category(c) == "Cc"), None)
    if control is not None:
        problems.append((key, f"holds the control character U+{ord(control):04X}: give the name as plain text"))


def _material(name: str, spec: _Table) -> Callable[[], Material]:
    v0, k = spec.table("initial_velocity"), spec.table("attenuation")
    low, high = k.angle_interval("fit_range_deg")
    parts = {
        "name": name, "kind": spec.take("kind", str), "friction": spec.number("friction"),
        "bulk_density": spec.number("bulk_density_kg_m3"),
        "initial_velocity": InitialVelocityFit(v0.number("intercept_m_s"), v0.number("per_opening_m_s_deg"),
                                               v0.number("per_diameter_m_s_mm")),
        "attenuation": AttenuationFit(k.number("intercept"), k.number("per_deg"),
                                      (np.radians(low), np.radians(high))),
        "repose": _repose(spec)}
    v0.done()
    k.done()
    return lambda: Material(**parts)


BLEND_ROUNDING = 0.005
"""How far a blend's mass fractions may sum past 1, as fractions written to two decimals do (0.34 + 0.33
+ 0.34)."""


def _blend(name: str, spec: _Table, materials: Mapping[str, Material]) -> Callable[[], Material]:
    weights = spec.table("blend")
    fractions = {part: weights.number(part) for part in list(weights.keys())}
    weights.done()
    kind = spec.take("kind", str)
    friction, density, repose = spec.number("friction"), spec.number("bulk_density_kg_m3"), _repose(spec)

    def make() -> Material:
        total = sum(fractions.values())
        if total > 1.0 + BLEND_ROUNDING:
            raise InvalidInput(f"{spec.path}.blend", f"the mass fractions sum to {total:g}, more than the whole "
                                                     "blend (1); a part left out, such as the paper's 5 % lump, is "
                                                     "simply not listed")
        parts = {choose(materials, part, f"{spec.path}.blend"): w for part, w in fractions.items()}
        made = blend(name, parts, friction=friction, bulk_density=density, repose=repose)
        if made.kind != kind:
            raise InvalidInput(f"{spec.path}.kind", f"the blend's parts are {made.kind}")
        return made

    return make


def _repose(spec: _Table) -> ReposeAngles:
    repose = spec.table("repose")
    angles = ReposeAngles(np.radians(repose.number("inner_deg")), np.radians(repose.number("outer_intercept_deg")),
                          repose.number("outer_per_chute"))
    repose.done()
    return angles


def _gear_rows(rows: list, path: str, problems: list) -> tuple[Gear, ...]:
    values = []
    for i, row in enumerate(rows):
        entry = _Table(row, f"{path}[{i}]", problems)
        values.append((entry.take("gear", int), entry.number("angle_deg"), entry.take("rings", int)))
        entry.done()
    _check_degrees(path, [angle for _, angle, _ in values], problems)
    return tuple(Gear(number, np.radians(angle), rings) for number, angle, rings in values)


def _check_degrees(path: str, angles_deg: list[float], problems: list):
    """Note angles [deg] that look like radians; a NaN placeholder (a problem already noted) is left out."""
    reason = radians_slip([a for a in angles_deg if not math.isnan(a)])
    if reason:
        problems.append((path, reason))


_MISSING = object()


class _Table:
    """A TOML table read key by key. A problem (missing, wrong type, implausible, unknown key) is
    added to ``problems`` and the read goes on with a placeholder, so that one pass finds them all."""

    def __init__(self, data, path: str, problems: list):
        self.path, self.seen, self.problems = path, set(), problems
        if not isinstance(data, Mapping):
            problems.append((path or "furnace_file", "must be a table"))
            data = {}
        self.data = data

    def keys(self):
        return self.data.keys()

    def _key(self, key) -> str:
        return f"{self.path}.{key}" if self.path else key

    def take(self, key, kind, default=_MISSING):
        self.seen.add(key)
        if key not in self.data:
            if default is _MISSING:
                self.problems.append((self._key(key), "is missing"))
                return None
            return default
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = self._float(key, value)
            if value is None:
                return None
        if not isinstance(value, kind) or isinstance(value, bool):
            self.problems.append((self._key(key), f"must be a {kind.__name__}, got {shown(value)}"))
            return None
        return value

    def _float(self, key, value: int) -> float | None:
        """An int of the file as a float; ``None``, a problem noted, for one too large for a float."""
        try:
            return float(value)
        except OverflowError:
            self.problems.append((self._key(key), f"is {TOO_LARGE_FOR_A_FLOAT}"))
            return None

    def name(self, key, table: Mapping, default=_MISSING) -> str | None:
        """A name that must be a key of the dispatch ``table``; an unknown one lists the valid names."""
        value = self.take(key, str, default)
        if value is not None and value not in table:
            self.problems.append((self._key(key), (f"unknown value {shown(value)}; valid values are "
                                                   f"{', '.join(sorted(table))}")))
        return value

    def number(self, key, default=_MISSING) -> float:
        return self._plausible(self._key(key), self.take(key, float, default))

    def _plausible(self, path: str, value) -> float:
        if value is None:
            return math.nan
        if not math.isfinite(value):
            self.problems.append((path, "must be finite"))
            return math.nan
        limits = plausible_range(path)
        problem = limits.problem(value) if limits else None
        if problem:
            self.problems.append((path, problem))
        return value

    def numbers(self, key, length: int) -> list[float]:
        """A list of ``length`` numbers, each checked against the key's plausible range."""
        values = self.take(key, list)
        if values is None or len(values) != length:
            if values is not None:
                self.problems.append((self._key(key), f"must hold {length} numbers, got {shown(values)}"))
            return [math.nan] * length
        numbers = []
        for value in values:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                self.problems.append((self._key(key), f"must hold numbers, got {shown(value)}"))
                numbers.append(math.nan)
            else:
                number = self._float(key, value)
                numbers.append(math.nan if number is None else self._plausible(self._key(key), number))
        return numbers

    def interval(self, key) -> list[float]:
        """Two numbers ``[low, high]`` with ``low < high``, each checked as :meth:`numbers` does."""
        low, high = self.numbers(key, 2)
        if low >= high:  # False for a NaN, which :meth:`numbers` has already reported
            self.problems.append((self._key(key), "must be [low, high] with low < high"))
        return [low, high]

    def angle_interval(self, key) -> list[float]:
        """An :meth:`interval` of angles [deg], noted where they look like radians."""
        values = self.interval(key)
        _check_degrees(self._key(key), values, self.problems)
        return values

    def labels(self, key, allowed: range) -> list[int]:
        """A non-empty list of distinct integers, each in ``allowed``."""
        values = self.take(key, list) or []
        if not values or any(isinstance(v, bool) or not isinstance(v, int) or v not in allowed for v in values) \
                or len(set(values)) != len(values):
            self.problems.append((self._key(key), (f"must be a non-empty list of distinct integers from "
                                                   f"{allowed.start} to {allowed.stop - 1}, got {shown(values)}")))
            return []
        return values

    def table(self, key) -> _Table:
        return _Table(self.take(key, Mapping) or {}, self._key(key), self.problems)

    def done(self):
        for key in sorted(set(self.data) - self.seen):
            nearest = difflib.get_close_matches(key, sorted(self.seen), n=1, cutoff=0.6)
            hint = f"; did you mean {nearest[0]!r}?" if nearest else f"; known keys: {', '.join(sorted(self.seen))}"
            self.problems.append((self._key(key), "is not a known key" + hint))

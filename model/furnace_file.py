"""A plant's furnace described in a TOML file: geometry, chute, feeder, materials, charging.

Units are part of the key names (``stack_angle_deg``, ``speed_rpm``); the loader converts them to
SI. Every key is checked: an unknown or misspelt key is an error naming its path, never ignored.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .charging import ChargingMatrix, Gear
from .errors import InvalidInput, choose
from .furnace import Chute, Feeder, Furnace
from .materials import AttenuationFit, InitialVelocityFit, Material, ReposeAngles, blend

DEFAULT_FURNACE = "furnace_1080.toml"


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
    reference_stock_line : float [m]
    memory_depth : float [m]
        Layers wholly below this depth are summarised, so that memory stays bounded.
    """

    name: str
    furnace: Furnace
    materials: Mapping[str, Material]
    matrix: ChargingMatrix
    batch_mass: Mapping[str, float]
    reference_stock_line: float
    memory_depth: float

    def material(self, name: str) -> Material:
        return choose(self.materials, name, "material")


def default_furnace() -> FurnaceConfig:
    """The paper's 1080 m^3 furnace (Table 6 and Sect. 3.4; docs/model.md, "The default furnace and its assumptions")."""
    return load_furnace(resources.files("burden.model.data").joinpath(DEFAULT_FURNACE))


def load_furnace(path) -> FurnaceConfig:
    """Read a furnace file; raise :class:`InvalidInput` naming the key that is wrong."""
    try:
        text = Path(path).read_text(encoding="utf-8") if not hasattr(path, "read_text") else path.read_text()
        data = tomllib.loads(text)
    except UnicodeDecodeError as exc:
        raise InvalidInput("furnace_file", f"cannot read {path}: not UTF-8 text ({exc.reason} at byte "
                                           f"{exc.start}); a furnace file is TOML, which is UTF-8") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InvalidInput("furnace_file", f"cannot read {path}: {exc}") from None
    return parse_furnace(data)


def parse_furnace(data: Mapping) -> FurnaceConfig:
    """Build a :class:`FurnaceConfig` from the parsed TOML tables."""
    top = _Table(data, "")
    geometry, chute, feeder = top.table("geometry"), top.table("chute"), top.table("feeder")
    gravity = top.number("gravity_m_s2", 9.81)
    furnace = Furnace(
        throat_radius=geometry.number("throat_diameter_m") / 2.0,
        throat_height=geometry.number("throat_height_m"),
        stack_angle=np.radians(geometry.number("stack_angle_deg")),
        stack_height=geometry.number("stack_height_m"),
        stock_rod_radius=geometry.number("stock_rod_radius_m"),
        gravity=gravity,
        chute=Chute(
            length=chute.number("length_m"),
            offset=chute.number("offset_m"),
            tip_clearance=chute.number("tip_clearance_m"),
            valve_height=chute.number("valve_height_m"),
            rotation_speed=2.0 * np.pi * chute.number("speed_rpm") / 60.0,
        ),
        feeder=Feeder(
            throttle_opening=np.radians(feeder.number("throttle_opening_deg")),
            pipe_diameter=feeder.number("pipe_diameter_mm") / 1000.0,
        ),
    )
    for table in (geometry, chute, feeder):
        table.done()
    materials = _materials(top.table("materials"))
    charging = top.table("charging")
    sequence = tuple(charging.take("sequence", list))
    gears = {m: _gears(charging.take(m, list), f"charging.{m}") for m in sequence}
    masses = charging.table("batch_mass_kg")
    batch_mass = {m: masses.number(m) for m in sequence}
    masses.done()
    for m in sequence:
        choose(materials, m, "charging.sequence")
        if not batch_mass[m] > 0:
            raise InvalidInput(f"charging.batch_mass_kg.{m}", "must be positive")
    reference = charging.number("reference_stock_line_m")
    charging.done()
    layers = top.table("layers")
    memory_depth = layers.number("memory_depth_m")
    layers.done()
    name = top.take("name", str)
    top.done()
    if not furnace.chute.suspension_depth < reference <= furnace.bottom_depth:
        raise InvalidInput("charging.reference_stock_line_m", "must lie between the chute's "
                                                              "suspension point and the stack bottom")
    if not reference < memory_depth <= furnace.bottom_depth:
        raise InvalidInput("layers.memory_depth_m", "must lie below the reference stock line and "
                                                    "no deeper than the stack bottom")
    return FurnaceConfig(name, furnace, materials, ChargingMatrix(gears, sequence), batch_mass,
                         reference, memory_depth)


def _materials(table: _Table) -> dict[str, Material]:
    """Plain materials first, then blends of them."""
    plain, blends = {}, {}
    for name in list(table.keys()):
        spec = table.table(name)
        (blends if "blend" in spec.data else plain)[name] = spec
    materials = {name: _material(name, spec) for name, spec in plain.items()}
    for name, spec in blends.items():
        parts_table = spec.table("blend")
        parts = {choose(materials, part, f"{spec.path}.blend"): parts_table.number(part)
                 for part in list(parts_table.keys())}
        parts_table.done()
        kind = spec.take("kind", str)
        materials[name] = blend(name, parts, friction=spec.number("friction"),
                                bulk_density=spec.number("bulk_density_kg_m3"), repose=_repose(spec))
        if materials[name].kind != kind:
            raise InvalidInput(f"{spec.path}.kind", f"the blend's parts are {materials[name].kind}")
        spec.done()
    table.done()
    return materials


def _material(name: str, spec: _Table) -> Material:
    v0, k = spec.table("initial_velocity"), spec.table("attenuation")
    low, high = k.take("fit_range_deg", list)
    material = Material(
        name=name,
        kind=spec.take("kind", str),
        friction=spec.number("friction"),
        bulk_density=spec.number("bulk_density_kg_m3"),
        initial_velocity=InitialVelocityFit(v0.number("intercept_m_s"), v0.number("per_opening_m_s_deg"),
                                            v0.number("per_diameter_m_s_mm")),
        attenuation=AttenuationFit(k.number("intercept"), k.number("per_deg"),
                                   (np.radians(float(low)), np.radians(float(high)))),
        repose=_repose(spec),
    )
    for table in (v0, k, spec):
        table.done()
    return material


def _repose(spec: _Table) -> ReposeAngles:
    repose = spec.table("repose")
    angles = ReposeAngles(np.radians(repose.number("inner_deg")), np.radians(repose.number("outer_intercept_deg")),
                          repose.number("outer_per_chute"))
    repose.done()
    return angles


def _gears(rows: list, path: str) -> tuple[Gear, ...]:
    gears = []
    for i, row in enumerate(rows):
        entry = _Table(row, f"{path}[{i}]")
        gears.append(Gear(int(entry.number("gear")), np.radians(entry.number("angle_deg")),
                          entry.take("rings", int)))
        entry.done()
    return tuple(gears)


class _Table:
    """A TOML table read key by key; :meth:`done` refuses keys nobody asked for."""

    def __init__(self, data, path: str):
        if not isinstance(data, Mapping):
            raise InvalidInput(path or "furnace_file", "must be a table")
        self.data, self.path, self.seen = data, path, set()

    def keys(self):
        return self.data.keys()

    def _key(self, key):
        return f"{self.path}.{key}" if self.path else key

    def take(self, key, kind, default=None):
        self.seen.add(key)
        if key not in self.data:
            if default is not None:
                return default
            raise InvalidInput(self._key(key), "is missing")
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise InvalidInput(self._key(key), f"must be a {kind.__name__}, got {value!r}")
        return value

    def number(self, key, default=None) -> float:
        value = self.take(key, float, default)
        if not np.isfinite(value):
            raise InvalidInput(self._key(key), "must be finite")
        return value

    def table(self, key) -> _Table:
        self.seen.add(key)
        return _Table(self.take(key, Mapping), self._key(key))

    def done(self):
        unknown = sorted(set(self.data) - self.seen)
        if unknown:
            raise InvalidInput(self._key(unknown[0]), "is not a known key")

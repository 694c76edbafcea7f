"""Scenes: which effects a computation includes and which outputs it needs (SPEC 11).

:class:`BurdenChain` plays the part of pvlib's ``ModelChain``: it runs only the stages that the
scene's outputs need, records which sub-models it used, how long each stage took and the
tolerances and residuals reached, and returns a typed :class:`ChainResult`.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

from . import landing as landing_models
from .charging import ChargeProfile, ChargingMatrix, Gear, lay_batch
from .correction import RootSearch, check_stock_line, correct_angles
from .descent import boundary_points, descend_to_stock_line, flat_bed, layer_structure
from .effects import Effects
from .errors import InvalidInput, PhysicallyImpossible, UnknownName, choose
from .furnace_file import FurnaceConfig
from .profile import MAX_HEAP_ITERATIONS, grid_nodes
from .ratio import top_charge_ratio
from .trajectory import (
    ATTENUATION_MODELS,
    ROTATION_TERMS,
    STATUS_NAMES,
    Stream,
    Trajectories,
    solve_trajectories,
    trajectory_points,
)

PRESETS = {
    "original": Effects(initial_velocity=False, attenuation="constant", constant_k=0.8, chute_rotation="paper"),
    "improved": Effects(),
}
"""The paper's two trajectory models (Table 7): without ``v0`` and with ``k = 0.8``, or Eqs. 5-11."""

LANDINGS = {"stock_line": "flat stock line at the measured depth (the paper)",
            "surface": "first crossing with the current burden surface"}

OUTPUTS = ("angles", "trajectories", "profile", "ratio_profile", "layers")
STAGES = ("correction", "trajectories", "charge", "ratio", "layers")
STAGES_FOR_OUTPUT = {
    "angles": ("correction",),
    "trajectories": ("correction", "trajectories"),
    "profile": ("correction", "charge"),
    "ratio_profile": ("correction", "charge", "ratio"),
    "layers": ("correction", "charge", "layers"),
}


@dataclass(frozen=True)
class Numerics:
    """Numerical settings: the knobs that trade accuracy for time.

    Parameters
    ----------
    root_method : {"illinois", "bisection"}
    angle_tolerance : float [rad]
        Step tolerance of the correction's root search.
    max_iterations : int
        Iteration cap of the root search (the paper's ND).
    angle_grid_step : float [rad]
        Grid that brackets the falling point's rising branch.
    ode_rtol : float [-]
        Relative tolerance of the integrated chute motion (``coriolis`` only).
    grid_cells : int
        Radial cells of the burden profile model.
    volume_tolerance : float [-]
        Heap volume tolerance ``eps`` of Eq. 4, relative to the ring volume.
    warmup_charges : int
        Charges laid before the reported one when no burden state is given, so that the
        reported charge lies on a surface shaped by the same matrix.
    min_coke_thickness : float [m]
        Below this coke thickness the ore/coke ratio is null.
    """

    root_method: str = "illinois"
    angle_tolerance: float = np.radians(1e-4)
    max_iterations: int = 60
    angle_grid_step: float = np.radians(1.0)
    ode_rtol: float = 1e-8
    grid_cells: int = 120
    volume_tolerance: float = 1e-6
    warmup_charges: int = 2
    min_coke_thickness: float = 0.01

    def root_search(self) -> RootSearch:
        return RootSearch(self.root_method, self.angle_tolerance, self.max_iterations, self.angle_grid_step)

    def check_profile(self):
        """Refuse profile-model settings out of range."""
        grid_nodes(self.grid_cells)
        if not (np.isfinite(self.volume_tolerance) and 0 < self.volume_tolerance <= 0.1):
            raise InvalidInput("numerics.volume_tolerance", "must lie in (0, 0.1]")
        if not (isinstance(self.warmup_charges, int) and 0 <= self.warmup_charges <= 20):
            raise InvalidInput("numerics.warmup_charges", "must be an integer in [0, 20]")
        if not (np.isfinite(self.min_coke_thickness) and self.min_coke_thickness > 0):
            raise InvalidInput("numerics.min_coke_thickness", "must be a positive thickness [m]")


@dataclass(frozen=True)
class Scene:
    """A preset, the effects it overrides, the outputs asked for and the numerics."""

    preset: str = "improved"
    effects: Effects = field(default_factory=Effects)
    outputs: tuple[str, ...] = ("angles",)
    numerics: Numerics = field(default_factory=Numerics)

    @classmethod
    def build(cls, preset: str = "improved", effects: Mapping | None = None,
              outputs: Iterable[str] = ("angles",), numerics: Mapping | None = None) -> Scene:
        """A validated scene; every unknown name raises an error that lists the valid ones."""
        base = choose(PRESETS, preset, "scene.preset")
        effects = dict(effects or {})
        valid_effects = {f.name for f in fields(Effects)}
        for key in effects:
            if key not in valid_effects:
                raise UnknownName("scene.effects", key, valid_effects)
        chosen = replace(base, **effects)
        for key, table in (("attenuation", ATTENUATION_MODELS), ("chute_rotation", ROTATION_TERMS),
                           ("landing", LANDINGS)):
            choose(table, getattr(chosen, key), f"scene.effects.{key}")
        for key in ("initial_velocity", "coriolis"):
            if not isinstance(getattr(chosen, key), bool):
                raise InvalidInput(f"scene.effects.{key}", "must be true or false")
        if not 0 < chosen.constant_k <= 1:
            raise InvalidInput("scene.effects.constant_k", "must lie in (0, 1]")
        outputs = tuple(dict.fromkeys(outputs))
        if not outputs:
            raise InvalidInput("scene.outputs", f"must name at least one of {', '.join(OUTPUTS)}")
        for name in outputs:
            choose(STAGES_FOR_OUTPUT, name, "scene.outputs")
        numerics = dict(numerics or {})
        valid_numerics = {f.name for f in fields(Numerics)}
        for key in numerics:
            if key not in valid_numerics:
                raise UnknownName("scene.numerics", key, valid_numerics)
        settings = Numerics(**numerics)
        settings.root_search()
        settings.check_profile()
        return cls(preset, chosen, outputs, settings)

    @property
    def stages(self) -> tuple[str, ...]:
        """The stages the outputs need, in the order they run."""
        needed = {s for name in self.outputs for s in STAGES_FOR_OUTPUT[name]}
        return tuple(s for s in STAGES if s in needed)

    def models(self) -> dict[str, object]:
        """The sub-models this scene uses, by effect."""
        return {"preset": self.preset, **vars(self.effects)}


@dataclass(frozen=True)
class GearAngle:
    """The correction of one gear.

    Attributes
    ----------
    material : str
    gear : int
    rings : int
    chute_angle : float [rad]
        Nominal, from the charging matrix.
    corrected_angle : float [rad]
        NaN where the stream cannot reach the burden (see ``status``).
    falling_point : float [m]
        At the corrected angle and the measured stock line; the wall radius after a collision.
    reference_falling_point : float [m]
        ``L``: nominal angle, reference stock line.
    target_falling_point : float [m]
        ``L'`` of Eq. 12.
    wall_collision : bool
        At the corrected angle and the measured stock line.
    collision_depth : float [m]
        NaN without a collision.
    attenuation_extrapolated : bool
        ``k`` used outside its fitted 20-45 deg.
    residual : float [m]
        ``|L(alpha') - L'|`` reached by the search.
    status : str
        One of :data:`burden.model.correction.GEAR_STATUS_NAMES`.
    """

    material: str
    gear: int
    rings: int
    chute_angle: float
    corrected_angle: float
    falling_point: float
    reference_falling_point: float
    target_falling_point: float
    wall_collision: bool
    collision_depth: float
    attenuation_extrapolated: bool
    residual: float
    status: str


@dataclass(frozen=True)
class TrajectoryPath:
    """Points of one gear's stream at its corrected angle, from the impact on the chute [m]."""

    material: str
    gear: int
    radius: np.ndarray
    depth: np.ndarray


@dataclass(frozen=True)
class StageRecord:
    """What one stage ran: its wall time [s], and named tolerances and residuals (with units)."""

    name: str
    seconds: float
    tolerances: Mapping[str, float] = field(default_factory=dict)
    residuals: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Diagnostics:
    """The models a chain used and the stages it ran, in order."""

    models: Mapping[str, object]
    stages: tuple[StageRecord, ...]


@dataclass(frozen=True)
class ChainResult:
    """The outputs of one run; an output the scene did not ask for is ``None``.

    Attributes
    ----------
    stock_line : float [m]
    reference_stock_line : float [m]
    angles : tuple of GearAngle
        Every gear of the matrix, in charging order.
    trajectories : tuple of TrajectoryPath or None
    profile, ratio_profile, layers : or None
        From the profile model (``burden.model.profile``, ``burden.model.ratio``, ``burden.model.descent``).
    bed : or None
        The burden state after the charge, when a charge was laid.
    diagnostics : Diagnostics
    """

    stock_line: float
    reference_stock_line: float
    angles: tuple[GearAngle, ...]
    trajectories: tuple[TrajectoryPath, ...] | None
    profile: object | None
    ratio_profile: object | None
    layers: object | None
    bed: object | None
    diagnostics: Diagnostics


@dataclass(frozen=True)
class TrajectoryRun:
    """Trajectories of one material at given angles, with their points and diagnostics."""

    material: str
    stock_line: float
    trajectories: Trajectories
    radius: np.ndarray
    depth: np.ndarray
    diagnostics: Diagnostics


class BurdenChain:
    """Runs a scene on a furnace: only the stages that the scene's outputs need.

    Parameters
    ----------
    config : FurnaceConfig
    scene : Scene
    """

    def __init__(self, config: FurnaceConfig, scene: Scene | None = None):
        self.config = config
        self.scene = scene or Scene()
        self._search = self.scene.numerics.root_search()
        self._streams: dict[tuple[str, ...], Stream] = {}

    def stream(self, materials: Sequence[str]) -> Stream:
        """The stream of each named material under this scene's effects (kept: they never change)."""
        key = tuple(materials)
        if key not in self._streams:
            self._streams[key] = Stream.of([self.config.material(m) for m in key], self.config.furnace,
                                           self.scene.effects)
        return self._streams[key]

    def trajectories(self, material: str, chute_angle, stock_line: float, surface=None) -> TrajectoryRun:
        """Trajectories of ``material`` at ``chute_angle`` [rad] down to ``stock_line`` [m].

        ``surface`` (a :class:`burden.model.landing.BurdenSurface`) is used with ``landing: surface``;
        without it the surface is the flat stock line.
        """
        started = time.perf_counter()
        furnace = self.config.furnace
        check_stock_line(furnace, stock_line)
        angles = np.atleast_1d(np.asarray(chute_angle, dtype=float))
        if angles.size == 0:
            raise InvalidInput("angles", "must hold at least one angle")
        stream = Stream.of(self.config.material(material), furnace, self.scene.effects)
        landing = self._landing(stock_line, surface)
        result = solve_trajectories(furnace, stream, angles, landing, self.scene.effects,
                                    self.scene.numerics.ode_rtol)
        radius, depth = trajectory_points(result, furnace.chute, furnace.gravity)
        record = StageRecord("trajectories", time.perf_counter() - started, self._flight_tolerances())
        return TrajectoryRun(material, stock_line, result, radius, depth,
                             Diagnostics(self.scene.models(), (record,)))

    def run(self, stock_line: float, reference_stock_line: float | None = None,
            matrix: ChargingMatrix | None = None, batches: Sequence[tuple[str, float]] | None = None,
            bed=None) -> ChainResult:
        """Correct the matrix for ``stock_line`` [m] and compute what the outputs need.

        Parameters
        ----------
        stock_line : float [m]
            The measured stock line.
        reference_stock_line : float [m], optional
            The furnace file's when omitted.
        matrix : ChargingMatrix, optional
            The furnace file's when omitted.
        batches : sequence of (material, mass [kg]), optional
            What to charge, in order; the furnace file's batches in the matrix's sequence when
            omitted. Used by the charge stage only.
        bed : optional
            The burden state to charge onto; without it a fresh bed is charged
            ``numerics.warmup_charges`` times first.
        """
        check_stock_line(self.config.furnace, stock_line)
        reference = self.config.reference_stock_line if reference_stock_line is None else reference_stock_line
        check_stock_line(self.config.furnace, reference, "reference_stock_line")
        matrix = matrix or self.config.matrix
        for material in matrix.gears:
            self.config.material(material)
        state = _RunState(stock_line, reference, matrix, batches, bed)
        records = []
        for stage in self.scene.stages:
            started = time.perf_counter()
            tolerances, residuals = getattr(self, f"_stage_{stage}")(state)
            records.append(StageRecord(stage, time.perf_counter() - started, tolerances, residuals))
        return ChainResult(
            stock_line=stock_line,
            reference_stock_line=reference,
            angles=state.angles,
            trajectories=state.paths,
            profile=state.profile,
            ratio_profile=state.ratio,
            layers=state.layers,
            bed=state.bed_after,
            diagnostics=Diagnostics(self.scene.models(), tuple(records)),
        )

    def _landing(self, stock_line, surface):
        if self.scene.effects.landing == "surface" and surface is not None:
            return surface
        return landing_models.FlatStockLine(stock_line)

    def _flight_tolerances(self) -> dict[str, float]:
        tolerances = {"flight_crossing_time_tolerance": landing_models.TIME_TOLERANCE}
        if self.scene.effects.coriolis:
            tolerances["ode_rtol"] = self.scene.numerics.ode_rtol
        return tolerances

    def _stage_correction(self, state: _RunState):
        rows = state.matrix.rows()
        stream = self.stream([m for m, _ in rows])
        nominal = np.array([g.chute_angle for _, g in rows])
        search = self._search
        result = correct_angles(self.config.furnace, stream, nominal, state.stock_line,
                                state.reference_stock_line, self.scene.effects, search,
                                self.scene.numerics.ode_rtol)
        state.corrections = result
        state.angles = _gear_angles(rows, result)
        residual = float(np.nanmax(result.residual)) if np.isfinite(result.residual).any() else 0.0
        tolerances = {"angle_tolerance_rad": search.tolerance, "max_iterations": float(search.max_iterations),
                      "angle_grid_step_rad": search.grid_step, **self._flight_tolerances()}
        return tolerances, {"max_falling_point_residual_m": residual, "iterations": float(result.iterations),
                            "converged": float(result.converged)}

    def _stage_trajectories(self, state: _RunState):
        furnace = self.config.furnace
        radius, depth = trajectory_points(state.corrections.corrected, furnace.chute, furnace.gravity)
        state.paths = tuple(TrajectoryPath(a.material, a.gear, radius[i], depth[i])
                            for i, a in enumerate(state.angles))
        return self._flight_tolerances(), {}

    def _stage_charge(self, state: _RunState):
        furnace, numerics = self.config.furnace, self.scene.numerics
        plans = [self._batch_plan(state, material, mass) for material, mass in self._batches(state)]
        bed, warmups = state.bed, 0
        if bed is None:
            bed, warmups = flat_bed(furnace, state.stock_line, numerics.grid_cells), numerics.warmup_charges
        warmed = None
        for _ in range(warmups):
            warmed = descend_to_stock_line(bed, furnace, state.stock_line)[0].top
            bed = self._charge(bed, state, plans)[0]
        before = bed
        state.bed_after, records = self._charge(bed, state, plans)
        if "profile" in self.scene.outputs:
            state.profile = ChargeProfile(state.stock_line, before.surface(furnace), state.bed_after.surface(furnace),
                                          records, warmups, numerics.volume_tolerance)
        rings = [r for b in records for r in b.rings]
        residuals = {
            "max_volume_residual": max(r.residual for r in rings),
            "charge_volume_residual_m3": abs(sum(b.laid_volume - b.volume for b in records)),
            "max_heap_iterations": float(max(r.iterations for r in rings)),
            "descent_m3": sum(b.descent.volume for b in records),
            "stock_line_shortfall_m": max(b.descent.shortfall for b in records),
        }
        if warmed is not None:
            entering = descend_to_stock_line(before, furnace, state.stock_line)[0].top
            change = furnace.depth_of_volume(entering) - furnace.depth_of_volume(warmed)
            residuals["warmup_surface_change_m"] = float(np.max(np.abs(change)))
        tolerances = {"volume_tolerance": numerics.volume_tolerance, "grid_cells": float(bed.cells),
                      "warmup_charges": float(warmups), "heap_iteration_cap": float(MAX_HEAP_ITERATIONS)}
        if self.scene.effects.landing == "surface":
            tolerances.update(self._flight_tolerances())
        return tolerances, residuals

    def _stage_ratio(self, state: _RunState):
        minimum = self.scene.numerics.min_coke_thickness
        state.ratio = top_charge_ratio(self.config.furnace, state.bed_after, self._closing_kind(state.matrix),
                                       minimum)
        residuals = {} if state.ratio is None else {
            "undefined_ore_to_coke_points": float(np.count_nonzero(np.isnan(state.ratio.ore_to_coke)))}
        return {"min_coke_thickness_m": minimum}, residuals

    def _stage_layers(self, state: _RunState):
        state.layers = layer_structure(state.bed_after, self.config.furnace, self.config.memory_depth)
        return ({"memory_depth_m": self.config.memory_depth},
                {"layers_kept": float(len(state.layers.kinds)), "layers_dropped": float(state.layers.dropped_layers)})

    def _batches(self, state: _RunState) -> list[tuple[str, float]]:
        """The batches to charge: as given, or the furnace file's in the matrix's sequence."""
        if state.batches is None:
            missing = [m for m in state.matrix.sequence if m not in self.config.batch_mass]
            if missing:
                raise InvalidInput("batches", f"the furnace file gives no batch mass for {', '.join(missing)}")
            return [(m, self.config.batch_mass[m]) for m in state.matrix.sequence]
        if not state.batches:
            raise InvalidInput("batches", "must hold at least one batch")
        for i, (material, mass) in enumerate(state.batches):
            choose(dict.fromkeys(state.matrix.sequence), material, f"batches[{i}].material")
            if not (np.isfinite(mass) and mass > 0):
                raise InvalidInput(f"batches[{i}].mass", f"must be a positive finite mass, got {mass!r}")
        return list(state.batches)

    def _batch_plan(self, state: _RunState, material: str, mass: float) -> _BatchPlan:
        """The corrected angles of ``material``'s gears and where their rings are aimed."""
        gears = state.matrix.gears[material]
        corrected = [a for a in state.angles if a.material == material]
        for a in corrected:
            if not np.isfinite(a.corrected_angle):
                raise PhysicallyImpossible(f"matrix.{material}.gear_{a.gear}",
                                           f"cannot be charged at a {state.stock_line:g} m stock line: {a.status}")
        angles = np.array([a.corrected_angle for a in corrected])
        aim = choose(AIMS, self.scene.effects.landing, "scene.effects.landing")(self, material, gears, corrected)
        return _BatchPlan(self.config.material(material), gears, angles, mass, aim)

    def _charge(self, bed, state: _RunState, plans):
        records = []
        for plan in plans:
            bed, record = lay_batch(self.config.furnace, bed, plan.material, plan.gears, plan.angles, plan.mass,
                                    plan.aim, state.stock_line, self.config.memory_depth,
                                    self.scene.numerics.volume_tolerance)
            records.append(record)
        return bed, tuple(records)

    def _closing_kind(self, matrix: ChargingMatrix) -> str:
        """The kind charged last in a charge: from the run's matrix when it holds ore and coke,
        else from the furnace file's."""
        for sequence in (matrix.sequence, self.config.matrix.sequence):
            kinds = [self.config.material(m).kind for m in sequence]
            if {"ore", "coke"} <= set(kinds):
                return kinds[-1]
        return "ore"


def _aim_at_stock_line(chain: BurdenChain, material: str, gears, corrected):
    """Every ring lands where the correction stage's trajectory met the flat stock line."""
    return np.repeat([a.falling_point for a in corrected], [g.rings for g in gears])


def _aim_at_surface(chain: BurdenChain, material: str, gears, corrected):
    """Each ring's trajectory is followed to the surface as the rings before it left it."""
    furnace, effects = chain.config.furnace, chain.scene.effects
    stream = Stream.of(chain.config.material(material), furnace, effects)
    angles = np.repeat([a.corrected_angle for a in corrected], [g.rings for g in gears])
    numbers = np.repeat([g.number for g in gears], [g.rings for g in gears])

    def aim(ring, surface):
        landing = landing_models.BurdenSurface(*boundary_points(furnace, grid_nodes(surface.size - 1), surface))
        t = solve_trajectories(furnace, stream, angles[ring], landing, effects, chain.scene.numerics.ode_rtol)
        if not t.moving:
            tip_depth = float(t.launch.depth)
            raise PhysicallyImpossible(
                f"matrix.{material}.gear_{numbers[ring]}",
                f"ring {ring + 1} of the batch: {t.status[0]}; the burden surface under the chute tip is at "
                f"{float(landing.depth_at(t.launch.radius)):.2f} m, the tip at {tip_depth:.2f} m")
        return float(t.falling_point)

    return aim


AIMS = {"stock_line": _aim_at_stock_line, "surface": _aim_at_surface}
"""How a charge finds each ring's falling point, by ``effects.landing``."""


@dataclass(frozen=True)
class _BatchPlan:
    material: object
    gears: tuple[Gear, ...]
    angles: np.ndarray
    mass: float
    aim: object


@dataclass
class _RunState:
    """What the stages of one run hand to each other."""

    stock_line: float
    reference_stock_line: float
    matrix: ChargingMatrix
    batches: Sequence[tuple[str, float]] | None
    bed: object | None
    corrections: object | None = None
    angles: tuple[GearAngle, ...] = ()
    paths: tuple[TrajectoryPath, ...] | None = None
    profile: object | None = None
    ratio: object | None = None
    layers: object | None = None
    bed_after: object | None = None


def _gear_angles(rows, c) -> tuple[GearAngle, ...]:
    """One :class:`GearAngle` per ``(material, gear)`` row of a correction."""
    new = c.corrected
    columns = zip(c.nominal_angle.tolist(), c.corrected_angle.tolist(), new.falling_point.tolist(),
                  c.reference_falling_point.tolist(), c.target_falling_point.tolist(), new.wall_collision.tolist(),
                  new.collision_depth.tolist(), new.attenuation_extrapolated.tolist(), c.residual.tolist(), c.status)
    return tuple(GearAngle(material, gear.number, gear.rings, *values) for (material, gear), values in zip(rows, columns))


__all__ = ["LANDINGS", "OUTPUTS", "PRESETS", "STAGES", "STATUS_NAMES", "BurdenChain", "ChainResult", "Diagnostics",
           "GearAngle", "Numerics", "Scene", "StageRecord", "TrajectoryPath", "TrajectoryRun"]

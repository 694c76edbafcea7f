"""Scenes: which effects a computation includes and which outputs it needs; the chain that runs them.

:class:`BurdenChain` plays the part of pvlib's ``ModelChain``. Its stages are listed explicitly
in :data:`STAGES`, each a callable with the stages it needs; :data:`OUTPUTS` names the stage that
produces each output. A run executes only the stages the scene's outputs need, in the order of
:data:`STAGES`, records how long each took with its tolerances and residuals, and returns a typed
:class:`ChainResult`. docs/model.md, "Scenes: effects and outputs", says how to add an effect,
an output or a material.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import NamedTuple

import numpy as np

from . import chute_ode
from . import landing as landing_models
from .charging import (
    BatchPlan,
    ChargeProfile,
    ChargingMatrix,
    Gear,
    WarmUp,
    charge,
    charge_batches,
    closing_kind,
    heaps_above_their_stream,
    plan_batch,
    warm_up,
)
from .correction import (
    AT_TILT_LIMIT,
    CORRECTIONS,
    OFF_TARGET,
    TARGETS,
    Corrections,
    CorrectionTable,
    RootSearch,
    check_stock_line,
    correct_angles,
    correct_angles_table,
    corrections_at,
    inside_furnace,
    rising_branch_range,
)
from .descent import BurdenBed, Descent, LayerStructure, descend_to_stock_line, layer_structure
from .effects import Effects
from .errors import (
    TOO_LARGE_FOR_A_FLOAT,
    InvalidInput,
    InvalidInputs,
    UnknownName,
    choose,
    is_integer,
    is_number,
    shown,
)
from .furnace_file import FurnaceConfig
from .profile import MAX_HEAP_ITERATIONS, grid_nodes
from .ratio import RatioProfile, top_charge_ratio
from .trajectory import OK, STATUS_NAMES, Stream, Trajectories, solve_trajectories, trajectory_points

PRESETS = {
    "original": Effects(initial_velocity=False, attenuation="constant", constant_k=0.8, chute_rotation="paper"),
    "improved": Effects(),
}
"""The paper's two trajectory models (Table 7): without ``v0`` and with ``k = 0.8``, or Eqs. 5-11."""


def changed_effects(preset: str, effects: Effects) -> dict[str, object]:
    """The effects of ``effects`` that differ from those of ``preset``, by name (``{"coriolis": True}``)."""
    base = choose(PRESETS, preset, "scene.preset")
    return {f.name: getattr(effects, f.name) for f in fields(Effects)
            if getattr(effects, f.name) != getattr(base, f.name)}


WARM_BEDS_KEPT = 32
"""Warmed-up beds a chain keeps (about 15 kB each at 120 cells), most recently used first."""


@dataclass(frozen=True)
class Numerics:
    """Numerical settings: the knobs that trade accuracy for time; checked when made.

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

    def __post_init__(self):
        self.root_search()
        grid_nodes(self.grid_cells)
        if not (is_number(self.volume_tolerance) and 0 < self.volume_tolerance <= 0.1):
            raise InvalidInput("numerics.volume_tolerance", "must lie in (0, 0.1], "
                               f"got {shown(self.volume_tolerance)}")
        if not (is_integer(self.warmup_charges) and 0 <= self.warmup_charges <= 20):
            raise InvalidInput("numerics.warmup_charges", "must be an integer in [0, 20], "
                               f"got {shown(self.warmup_charges)}")
        if not (is_number(self.min_coke_thickness) and self.min_coke_thickness > 0):
            raise InvalidInput("numerics.min_coke_thickness", "must be a positive thickness [m], "
                               f"got {shown(self.min_coke_thickness)}")
        if not (is_number(self.ode_rtol) and chute_ode.MIN_RTOL <= self.ode_rtol <= 1e-2):
            raise InvalidInput("numerics.ode_rtol", f"must lie in [{chute_ode.MIN_RTOL:g}, 1e-2], "
                               f"got {shown(self.ode_rtol)}")

    def root_search(self) -> RootSearch:
        return RootSearch(self.root_method, self.angle_tolerance, self.max_iterations, self.angle_grid_step)


WARNINGS = {
    "attenuation_extrapolated": "k(alpha) is used outside the chute angles its fit was made on (Eqs. 9-11)",
    "at_tilt_limit": "the corrected angle would leave the chute's tilt range; it is held at the limit",
    "wall_collision": "the stream hits the furnace wall before it lands",
    "charged_twice": "a material charged twice in a row against the furnace's charging sequence",
    "warmup_not_settled": "the warm-up charges have not settled the surface the reported charge lies on",
    "heap_above_stream": "a heap piles above where its stream starts (the chute tip, or the throttle valve): "
                         "the flat stock line's falling point overstates it",
    "stock_line_shortfall": "the surface at the stock rod already lay below the stock line: the bed did not move",
}
"""The warnings a run can give, by kind: the answer is still given, but an operator should look."""
WARMUP_SETTLED_M = 0.01
"""A warmed-up surface [m] that still moves more than this over the last warm-up charge has not settled."""
SHORTFALL_NOTED_M = 0.01
"""A surface [m] this far below the stock line at the rod, before a batch, is a warning (``stock_line_shortfall``)."""


@dataclass(frozen=True)
class RunWarning:
    """Something an operator should see in an answer: its kind (:data:`WARNINGS`), a sentence, and
    the gear it concerns, if one."""

    kind: str
    message: str
    material: str | None = None
    gear: int | None = None


class GearAngle(NamedTuple):
    """The correction of one gear.

    Immutable and typed as the results' dataclasses are, but a named tuple: every correction
    makes one per gear, and a frozen dataclass's ``__init__`` costs five times as much.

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
        ``L'``, the target of the scene's correction (for ``ratio_profile`` the falling point the
        match settled on; 0 on the axis).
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
    warnings : tuple of str
        The kinds (:data:`WARNINGS`) that concern this gear.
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
    warnings: tuple[str, ...] = ()

    def warned(self) -> tuple[RunWarning, ...]:
        """This gear's warnings as sentences."""
        if not self.warnings:
            return ()
        where = f"{self.material} gear {self.gear}"
        said = {
            "attenuation_extrapolated": f"{where}: k is extrapolated at {math.degrees(self.corrected_angle):.2f} deg",
            "wall_collision": f"{where}: the stream hits the wall at {self.collision_depth:.2f} m depth",
            "at_tilt_limit": f"{where}: held at {math.degrees(self.corrected_angle):.2f} deg, the limit of the "
                             f"chute's tilt range; it lands at {self.falling_point:.3f} m instead of "
                             f"{self.target_falling_point:.3f} m",
        }
        return tuple(RunWarning(kind, said.get(kind, f"{where}: {WARNINGS[kind]}"), self.material, self.gear)
                     for kind in self.warnings)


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
    """The models a chain used (the preset, every effect and the correction) and the stages it
    ran, in order."""

    preset: str
    effects: Effects
    stages: tuple[StageRecord, ...]
    correction: str = "eq12"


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
    profile : burden.model.charging.ChargeProfile or None
    ratio_profile : burden.model.ratio.RatioProfile or None
        None also when the charge on top is not one of ore on coke (or coke on ore).
    layers : burden.model.descent.LayerStructure or None
    bed : burden.model.descent.BurdenBed or None
        The burden state after the charge, when a charge was laid.
    diagnostics : Diagnostics
    warnings : tuple of RunWarning
        Every gear's, then the stages'.
    """

    stock_line: float
    reference_stock_line: float
    angles: tuple[GearAngle, ...]
    trajectories: tuple[TrajectoryPath, ...] | None
    profile: ChargeProfile | None
    ratio_profile: RatioProfile | None
    layers: LayerStructure | None
    bed: BurdenBed | None
    diagnostics: Diagnostics
    warnings: tuple[RunWarning, ...] = ()


@dataclass(frozen=True)
class TrajectoryRun:
    """Trajectories of one material at given angles, with their points, diagnostics and warnings."""

    material: str
    stock_line: float
    trajectories: Trajectories
    radius: np.ndarray
    depth: np.ndarray
    diagnostics: Diagnostics
    warnings: tuple[RunWarning, ...] = ()


@dataclass(frozen=True)
class TableRun:
    """The corrected angle of every gear across many stock lines: a lookup table for a PLC.

    Attributes
    ----------
    corrections : burden.model.correction.CorrectionTable
        Rows are the stock lines, columns the gears.
    reference_stock_line : float [m]
    materials : tuple of str
        Of each gear (column), in charging order.
    gears : tuple of Gear
        Each column's gear, with its nominal angle.
    diagnostics : Diagnostics
        One ``correction`` stage, over every line.
    """

    corrections: CorrectionTable
    reference_stock_line: float
    materials: tuple[str, ...]
    gears: tuple[Gear, ...]
    diagnostics: Diagnostics


MAX_TABLE_LINES = 1000
"""Stock lines one correction table may hold."""


@dataclass
class RunState:
    """What the stages of one run hand to each other; a stage fills its own fields."""

    stock_line: float
    reference_stock_line: float
    matrix: ChargingMatrix
    batches: Sequence[tuple[str, float]] | None
    bed: BurdenBed | None
    corrections: Corrections | None = None
    angles: tuple[GearAngle, ...] = ()
    paths: tuple[TrajectoryPath, ...] | None = None
    profile: ChargeProfile | None = None
    ratio: RatioProfile | None = None
    layers: LayerStructure | None = None
    bed_after: BurdenBed | None = None
    warnings: list[RunWarning] = field(default_factory=list)

    def landing_surface(self, furnace) -> landing_models.BurdenSurface | None:
        """The burden surface a gear aims at with ``landing: surface``: the bed given, descended to
        the stock line; None for a what-if (its bed is warmed up only in the charge stage)."""
        if self.bed is None:
            return None
        return descend_to_stock_line(self.bed, furnace, self.stock_line)[0].surface(furnace)


StageReport = tuple[dict[str, float], dict[str, float]]
"""A stage's tolerances and residuals, by name with the unit in the name."""


@dataclass(frozen=True)
class Stage:
    """One stage of the chain: ``run(chain, state)`` fills its fields of ``state`` and reports."""

    name: str
    needs: tuple[str, ...]
    run: Callable[[BurdenChain, RunState], StageReport]


def _correction(chain: BurdenChain, state: RunState) -> StageReport:
    """The scene's correction (:data:`CORRECTION_RUNS`), its gears and their warnings."""
    tolerances, residuals = CORRECTION_RUNS[chain.correction](chain, state)
    state.angles = _gear_angles(chain.gears(state.matrix).rows, state.corrections)
    state.warnings.extend(w for a in state.angles if a.warnings for w in a.warned())
    search = chain.search
    return ({"angle_tolerance_rad": search.tolerance, "max_iterations": float(search.max_iterations),
             "angle_grid_step_rad": search.grid_step, **chain.flight_tolerances(), **tolerances}, residuals)


def _aimed(chain: BurdenChain, state: RunState) -> StageReport:
    """A closed-form target (:data:`burden.model.correction.TARGETS`): each gear aims at its
    falling point, on the surface of the bed given when the landing is ``surface``."""
    state.corrections = chain.correct(state, chain.correction)
    return {}, _search_residuals(state.corrections)


def _matched(chain: BurdenChain, state: RunState) -> StageReport:
    """``ratio_profile``: the angles whose steady-state charge best matches the reference profile
    (:mod:`burden.model.matching`), started from the path line; the charge machinery runs here."""
    from .matching import DIFF_STEP, match_ratio_profile

    steady, matrix = chain.steady_charge(state)
    start = chain.correct(replace(state, matrix=matrix), "path_line")
    rows = matrix.rows()
    nominal = np.array([g.chute_angle for _, g in rows])
    free = np.isin(start.status_code, (OK, AT_TILT_LIMIT))
    # A gear the path line does not reach (or keeps on the axis) stays at its angle, with its status.
    kept = np.where(np.isfinite(start.corrected_angle), start.corrected_angle, nominal)
    match = match_ratio_profile(steady, chain.reference_profile(steady, matrix, state.reference_stock_line),
                                kept, free, chain.match_bounds(steady, state.stock_line), nominal, state.stock_line,
                                MATCH_TOLERANCE)
    position = {row: i for i, row in reversed(list(enumerate(rows)))}
    order = [position[r] for r in state.matrix.rows()]
    matched, moved = chain.correct(state, "path_line", match.angles[order]), free[order]
    state.corrections = replace(matched, **{name: np.where(moved, getattr(matched, name), getattr(start, name)[order])
                                            for name in ("status_code", "target_falling_point", "residual")})
    tolerances = {"match_tolerance": MATCH_TOLERANCE, "match_diff_step": DIFF_STEP}
    residuals = {**_search_residuals(start), "match_iterations": float(match.iterations),
                 "charge_evaluations": float(match.evaluations), "ore_fraction_rms_start": match.start_rms,
                 "ore_fraction_rms": match.rms, "match_converged": float(match.converged)}
    return tolerances, residuals


def _search_residuals(result: Corrections) -> dict[str, float]:
    residual = max((r for r, status in zip(result.values("residual"), result.values("status_code"))
                    if math.isfinite(r) and status not in OFF_TARGET), default=0.0)
    return {"max_falling_point_residual_m": residual, "iterations": float(result.iterations),
            "converged": float(result.converged)}


CORRECTION_RUNS = {**dict.fromkeys(TARGETS, _aimed), "ratio_profile": _matched}
"""How the correction stage runs each correction of :data:`burden.model.correction.CORRECTIONS`."""
MATCH_TOLERANCE = 3e-3
"""``ftol`` and ``xtol`` of the profile match (:func:`burden.model.matching.match_ratio_profile`)."""


def _trajectories(chain: BurdenChain, state: RunState) -> StageReport:
    """Each gear's stream, down to the flat stock line, or with ``landing: surface`` to the burden
    surface drawn with it: after the charge when one was laid, else the bed given."""
    furnace = chain.config.furnace
    corrected = state.corrections.corrected
    if chain.scene.effects.landing == "surface":
        surface = state.bed_after.surface(furnace) if state.bed_after is not None else state.landing_surface(furnace)
        if surface is not None:
            rows = state.matrix.rows()
            corrected = solve_trajectories(furnace, chain.stream([m for m, _ in rows]),
                                           state.corrections.corrected.chute_angle, surface, chain.scene.effects,
                                           chain.scene.numerics.ode_rtol)
    radius, depth = trajectory_points(corrected, furnace.chute, furnace.gravity)
    state.paths = tuple(TrajectoryPath(a.material, a.gear, radius[i], depth[i]) for i, a in enumerate(state.angles))
    return chain.flight_tolerances(), {}


def _charge(chain: BurdenChain, state: RunState) -> StageReport:
    config, numerics = chain.config, chain.scene.numerics
    plans = chain.plans(state)
    warmed, reused = (WarmUp(state.bed, 0, None), False) if state.bed is not None else chain.warmed_bed(state, plans)
    state.bed_after, records = charge(config.furnace, warmed.bed, plans, state.stock_line, config.memory_depth,
                                      numerics.volume_tolerance)
    if "profile" in chain.scene.outputs:
        state.profile = ChargeProfile(state.stock_line, warmed.bed.surface(config.furnace),
                                      state.bed_after.surface(config.furnace), records, warmed.charges,
                                      numerics.volume_tolerance)
    state.warnings.extend(_charge_warnings(config.furnace, records))
    rings = [r for b in records for r in b.rings]
    residuals = {
        "max_volume_residual": max(r.residual for r in rings),
        "charge_volume_residual_m3": abs(sum(b.laid_volume - b.volume for b in records)),
        "max_heap_iterations": float(max(r.iterations for r in rings)),
        "descent_m3": sum(b.descent.volume for b in records),
        "stock_line_shortfall_m": max(b.descent.shortfall for b in records),
    }
    if warmed.surface_change is not None:
        residuals["warmup_surface_change_m"] = warmed.surface_change
        residuals["warmup_reused"] = float(reused)
        if warmed.surface_change > WARMUP_SETTLED_M:
            state.warnings.append(RunWarning("warmup_not_settled", (
                f"the surface under the reported charge still moved {warmed.surface_change * 1000:.0f} mm over the "
                f"last of {warmed.charges} warm-up charges; more warmup_charges settle it")))
    tolerances = {"volume_tolerance": numerics.volume_tolerance, "grid_cells": float(warmed.bed.cells),
                  "warmup_charges": float(warmed.charges), "heap_iteration_cap": float(MAX_HEAP_ITERATIONS)}
    if chain.scene.effects.landing == "surface":
        tolerances.update(chain.flight_tolerances())
    return tolerances, residuals


def _charge_warnings(furnace, records) -> list[RunWarning]:
    """Of each batch: a heap above where its stream starts, a bed that lay below the stock line."""
    warnings = []
    for batch in records:
        for ring, start, where in heaps_above_their_stream(furnace, batch):
            warnings.append(RunWarning("heap_above_stream", (
                f"{batch.material} gear {ring.gear}: its heap reaches z = {ring.apex_depth:.2f} m, above {where} "
                f"(z = {start:.2f} m) that feeds it; no stream lands that high, so the model's heap stands taller "
                f"there than the furnace's"), batch.material, ring.gear))
        warnings.extend(_shortfall_warnings(batch.descent, f"the {batch.material} batch", "the batch lies",
                                            batch.material))
    return warnings


def _shortfall_warnings(descent: Descent, whose: str, what: str, material: str) -> list[RunWarning]:
    """``stock_line_shortfall`` if the surface at the rod lay below the stock line ``descent`` was for."""
    if descent.shortfall <= SHORTFALL_NOTED_M:
        return []
    return [RunWarning("stock_line_shortfall", (
        f"{whose}: the surface at the stock rod lay {descent.shortfall:.2f} m below the {descent.stock_line:g} m "
        f"stock line, so the bed did not descend and {what} that much lower than the stock line says"), material)]


def _ratio(chain: BurdenChain, state: RunState) -> StageReport:
    config, minimum = chain.config, chain.scene.numerics.min_coke_thickness
    kind = closing_kind((state.matrix.sequence, config.matrix.sequence), config.materials)
    state.ratio = top_charge_ratio(config.furnace, state.bed_after, kind, minimum)
    residuals = {} if state.ratio is None else {
        "undefined_ore_to_coke_points": float(np.count_nonzero(np.isnan(state.ratio.ore_to_coke)))}
    return {"min_coke_thickness_m": minimum}, residuals


def _layers(chain: BurdenChain, state: RunState) -> StageReport:
    depth = chain.config.memory_depth
    state.layers = layer_structure(state.bed_after, chain.config.furnace, depth)
    return ({"memory_depth_m": depth},
            {"layers_kept": float(len(state.layers.kinds)), "layers_dropped": float(state.layers.dropped_layers)})


STAGES = (
    Stage("correction", (), _correction),
    Stage("charge", ("correction",), _charge),
    Stage("trajectories", ("correction",), _trajectories),
    Stage("ratio", ("charge",), _ratio),
    Stage("layers", ("charge",), _layers),
)
"""The chain's stages in the order they run, each with the stages it needs. The trajectories run
after the charge (when there is one) so that with ``landing: surface`` they end on its surface."""

OUTPUTS = {"angles": "correction", "trajectories": "trajectories", "profile": "charge",
           "ratio_profile": "ratio", "layers": "layers"}
"""Each output and the stage that produces it."""

_STAGE_BY_NAME = {stage.name: stage for stage in STAGES}


def stages_for(outputs: Iterable[str]) -> tuple[Stage, ...]:
    """The stages ``outputs`` need, with the stages those need, in the order of :data:`STAGES`."""
    needed, pending = set(), [OUTPUTS[o] for o in outputs]
    while pending:
        name = pending.pop()
        if name not in needed:
            needed.add(name)
            pending.extend(_STAGE_BY_NAME[name].needs)
    return tuple(stage for stage in STAGES if stage.name in needed)


@dataclass(frozen=True)
class Scene:
    """A preset, the effects it overrides, the outputs asked for, the numerics and the correction.

    ``correction`` names one of :data:`burden.model.correction.CORRECTIONS`; None takes the
    furnace file's (``charging.correction``). Checked when made: :meth:`build` makes one from
    mappings, and a scene made directly is held to the same names and types.
    """

    preset: str = "improved"
    effects: Effects = field(default_factory=Effects)
    outputs: tuple[str, ...] = ("angles",)
    numerics: Numerics = field(default_factory=Numerics)
    correction: str | None = None

    @classmethod
    def build(cls, preset: str = "improved", effects: Mapping | None = None,
              outputs: Iterable[str] = ("angles",), numerics: Mapping | None = None,
              correction: str | None = None) -> Scene:
        """A validated scene; every unknown name raises an error that lists the valid ones."""
        base = choose(PRESETS, preset, "scene.preset")
        return cls(preset, replace(base, **_known(effects, Effects, "scene.effects")), tuple(dict.fromkeys(outputs)),
                   Numerics(**_known(numerics, Numerics, "scene.numerics")), correction)

    def __post_init__(self):
        base = choose(PRESETS, self.preset, "scene.preset")
        for name, kind in (("effects", Effects), ("numerics", Numerics), ("outputs", tuple)):
            _check_type(f"scene.{name}", getattr(self, name), kind, "Scene.build takes a mapping, or any iterable of "
                                                                      "outputs")
        if not self.outputs:
            raise InvalidInput("scene.outputs", f"must name at least one of {', '.join(OUTPUTS)}")
        for name in self.outputs:
            choose(OUTPUTS, name, "scene.outputs")
        if self.correction is not None:
            choose(CORRECTIONS, self.correction, "scene.correction")
        # The preset's own constant_k (echoed back from an answer's models, say) is harmless.
        if self.effects.attenuation != "constant" and self.effects.constant_k != base.constant_k:
            raise InvalidInput("scene.effects.constant_k", f"is read only with attenuation 'constant', and this "
                                                           f"scene's is {self.effects.attenuation!r}: set attenuation "
                                                           "to 'constant' too, or leave constant_k out")

    @property
    def stages(self) -> tuple[str, ...]:
        """The names of the stages the outputs need, in the order they run."""
        return tuple(stage.name for stage in stages_for(self.outputs))


def _is_number_type(kind: type) -> bool:
    """Whether values of type ``kind`` are ints or floats (numpy's too), not bools; finite or not."""
    return kind is not bool and issubclass(kind, (int, float, np.integer, np.floating))


def _number(value, name: str, quantity: str) -> float:
    """``value`` as a Python float (a numpy float32 would carry its precision through the model), if
    it is an int or a float (numpy's too) and not a bool."""
    if not _is_number_type(type(value)):
        raise InvalidInput(name, f"expected {quantity} as a number, got {type(value).__name__}")
    try:
        return float(value)
    except OverflowError:
        raise InvalidInput(name, f"expected {quantity} as a number, got an int {TOO_LARGE_FOR_A_FLOAT}") from None


def _table_lines(stock_lines) -> list:
    """A correction table's ``stock_lines``, a sequence or a 1-d array of 1 to :data:`MAX_TABLE_LINES`
    entries, as a list; each entry is checked as a stock line after this."""
    if isinstance(stock_lines, np.ndarray):
        if stock_lines.ndim != 1:
            raise InvalidInput("stock_lines", f"expected a sequence or a 1-d array of stock lines [m], got an array "
                                              f"of {stock_lines.ndim} dimensions")
        stock_lines = stock_lines.tolist()
    elif isinstance(stock_lines, (str, bytes)) or not isinstance(stock_lines, Sequence):
        raise InvalidInput("stock_lines", f"expected a sequence of stock lines [m], got {type(stock_lines).__name__}")
    if not 1 <= len(stock_lines) <= MAX_TABLE_LINES:
        raise InvalidInput("stock_lines", f"must hold 1 to {MAX_TABLE_LINES} stock lines")
    return list(stock_lines)


def _check_type(name: str, value, kind: type, how: str):
    if not isinstance(value, kind):
        raise InvalidInput(name, f"expected {kind.__name__}, got {type(value).__name__} ({how})")


def _known(values: Mapping | None, kind, path: str) -> dict:
    """``values`` as keyword arguments of the dataclass ``kind``; an unknown key lists the known ones."""
    values = dict(values or {})
    valid = {f.name for f in fields(kind)}
    for key in values:
        if key not in valid:
            raise UnknownName(path, key, valid)
    return values


class MatrixGears(NamedTuple):
    """A charging matrix's ``(material, gear)`` rows in charging order, their stream and their
    nominal angles [rad] (read-only)."""

    rows: tuple[tuple[str, Gear], ...]
    stream: Stream
    nominal: np.ndarray


class BurdenChain:
    """Runs a scene on a furnace: only the stages that the scene's outputs need.

    A chain keeps what never changes for its scene (the stream of each material, the gears of the
    matrix it last corrected) and, within :data:`WARM_BEDS_KEPT` entries, the warmed-up bed of
    each what-if (stock line, reference, matrix, batches), which a repeated what-if charges on
    again instead of warming up anew. It can be shared between threads.

    Parameters
    ----------
    config : FurnaceConfig
    scene : Scene
    """

    def __init__(self, config: FurnaceConfig, scene: Scene | None = None):
        _check_type("config", config, FurnaceConfig, "load_furnace or default_furnace makes one")
        if scene is not None:
            _check_type("scene", scene, Scene, "Scene.build makes one from mappings")
        self.config = config
        self.scene = scene or Scene()
        self.correction = self.scene.correction or config.correction
        self.search = self.scene.numerics.root_search()
        self._stages = stages_for(self.scene.outputs)
        self._streams: dict[tuple[str, ...], Stream] = {}
        self._last_gears: tuple[ChargingMatrix | None, MatrixGears | None] = (None, None)
        self._warm_beds: OrderedDict[tuple, WarmUp] = OrderedDict()
        self._reference_profiles: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self._lock = threading.Lock()

    def stream(self, materials: Sequence[str]) -> Stream:
        """The stream of each named material under this scene's effects (kept: they never change)."""
        key = tuple(materials)
        if key not in self._streams:
            self._streams[key] = Stream.of([self.config.material(m) for m in key], self.config.furnace,
                                           self.scene.effects)
        return self._streams[key]

    def gears(self, matrix: ChargingMatrix) -> MatrixGears:
        """The gears of ``matrix`` in charging order, their stream and nominal angles, kept for the
        matrix last asked for or one equal to it (the service makes a new one for each request;
        a matrix never changes)."""
        last, gears = self._last_gears
        if last is matrix or last == matrix:
            return gears
        rows = tuple(matrix.rows())
        nominal = np.array([g.chute_angle for _, g in rows])
        nominal.flags.writeable = False
        gears = MatrixGears(rows, self.stream([m for m, _ in rows]), nominal)
        self._last_gears = (matrix, gears)
        return gears

    def diagnostics(self, records: Sequence[StageRecord]) -> Diagnostics:
        return Diagnostics(self.scene.preset, self.scene.effects, tuple(records), self.correction)

    def correct(self, state: RunState, target: str, angles=None) -> Corrections:
        """The run's matrix corrected for its stock line with the closed-form ``target``, or set at
        ``angles`` [rad] (one per gear); aimed at the bed given with ``landing: surface``."""
        furnace, effects, numerics = self.config.furnace, self.scene.effects, self.scene.numerics
        surface = state.landing_surface(furnace) if effects.landing == "surface" else None
        _, stream, nominal = self.gears(state.matrix)
        if angles is not None:
            return corrections_at(furnace, stream, nominal, angles, state.stock_line, state.reference_stock_line,
                                  effects, numerics.ode_rtol, self.config.tilt_range, surface, self.search)
        return correct_angles(furnace, stream, nominal, state.stock_line, state.reference_stock_line, effects,
                              self.search, numerics.ode_rtol, target, self.config.tilt_range, surface)

    def steady_charge(self, state: RunState):
        """What the profile match lays: the run's matrix in its sequence, with the run's batch masses
        where it gives them, else the furnace file's. A dump (a bed given) charges one material: its
        gears replace the furnace file's in the file's matrix."""
        from .matching import SteadyCharge

        config, numerics = self.config, self.scene.numerics
        matrix = state.matrix if state.bed is None else config.matrix.with_gears(state.matrix.gears)
        masses = {**config.batch_mass, **dict(state.batches or ())}
        batches = charge_batches(matrix, masses, [(m, masses[m]) for m in matrix.sequence if m in masses])
        steady = SteadyCharge(
            config.furnace, tuple((config.material(m), matrix.gears[m], mass) for m, mass in batches),
            tuple(self.stream([m] * len(matrix.gears[m])) for m, _ in batches), self.scene.effects, numerics.ode_rtol,
            numerics.grid_cells, numerics.warmup_charges, config.memory_depth, numerics.volume_tolerance,
            closing_kind((matrix.sequence, config.matrix.sequence), config.materials), numerics.min_coke_thickness)
        return steady, matrix

    def reference_profile(self, steady, matrix: ChargingMatrix, reference_stock_line: float) -> np.ndarray:
        """The ore fraction [-] of the nominal angles' steady-state charge at the reference stock
        line (kept per matrix, batches and reference, as the warmed-up beds are)."""
        from .matching import ore_fraction_profile

        key = (reference_stock_line, tuple(matrix.rows()), tuple(mass for _, _, mass in steady.batches))
        with self._lock:
            if key in self._reference_profiles:
                self._reference_profiles.move_to_end(key)
                return self._reference_profiles[key]
        nominal = [g.chute_angle for _, g in matrix.rows()]
        fraction = ore_fraction_profile(steady, nominal, reference_stock_line)
        fraction.flags.writeable = False
        with self._lock:
            self._reference_profiles[key] = fraction
            while len(self._reference_profiles) > WARM_BEDS_KEPT:
                self._reference_profiles.popitem(last=False)
        return fraction

    def match_bounds(self, steady, stock_line: float) -> list[tuple[float, float]]:
        """Each batch's range of angles [rad] for the profile match: the chute's tilt range, kept
        to the rising branch of its falling point at ``stock_line`` [m]."""
        low, high = self.config.tilt_range
        bounds = []
        for stream in steady.streams:
            first, peak = rising_branch_range(self.config.furnace, stream.take([0]), stock_line, self.scene.effects,
                                              self.search, self.scene.numerics.ode_rtol)
            bounds.append((max(low, float(first[0])), min(high, float(peak[0]))))
        return bounds

    def trajectories(self, material: str, chute_angle, stock_line: float, bed: BurdenBed | None = None
                     ) -> TrajectoryRun:
        """Trajectories of ``material`` at ``chute_angle`` [rad] down to ``stock_line`` [m].

        With ``landing: surface`` and a ``bed``, the stream lands on the bed descended to
        ``stock_line`` as the next dump would find it; a bed already below the stock line stays
        there (warning ``stock_line_shortfall``, residual ``stock_line_shortfall_m``). Otherwise
        it lands on the flat stock line.
        """
        started = time.perf_counter()
        furnace = self.config.furnace
        stock_line = self.check_stock_line_in_furnace(stock_line)
        angles = np.atleast_1d(np.asarray(chute_angle, dtype=float))
        if angles.size == 0:
            raise InvalidInput("angles", "must hold at least one angle")
        stream = Stream.of(self.config.material(material), furnace, self.scene.effects)
        landing, warnings, residuals = landing_models.FlatStockLine(stock_line), [], {}
        if self.scene.effects.landing == "surface" and bed is not None:
            descended, descent = descend_to_stock_line(bed, furnace, stock_line)
            landing, residuals = descended.surface(furnace), {"stock_line_shortfall_m": descent.shortfall}
            warnings = _shortfall_warnings(descent, f"the {material} stream", "the stream lands", material)
        result = solve_trajectories(furnace, stream, angles, landing, self.scene.effects,
                                    self.scene.numerics.ode_rtol)
        radius, depth = trajectory_points(result, furnace.chute, furnace.gravity)
        record = StageRecord("trajectories", time.perf_counter() - started, self.flight_tolerances(), residuals)
        return TrajectoryRun(material, stock_line, result, radius, depth, self.diagnostics((record,)),
                             tuple(warnings))

    def run(self, stock_line: float, reference_stock_line: float | None = None,
            matrix: ChargingMatrix | None = None, batches: Sequence[tuple[str, float]] | None = None,
            bed: BurdenBed | None = None) -> ChainResult:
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
        bed : BurdenBed, optional
            The burden state to charge onto; without it a fresh bed is charged
            ``numerics.warmup_charges`` times first.
        """
        stock_line, reference, matrix = self._checked(stock_line, reference_stock_line, matrix)
        if bed is not None:
            _check_type("bed", bed, BurdenBed, "the bed_after of an earlier run")
        if batches is not None:
            batches = [self._checked_batch(batch, f"batches[{i}]") for i, batch in enumerate(batches)]
        state = RunState(stock_line, reference, matrix, batches, bed)
        records = []
        for stage in self._stages:
            started = time.perf_counter()
            tolerances, residuals = stage.run(self, state)
            records.append(StageRecord(stage.name, time.perf_counter() - started, tolerances, residuals))
        return ChainResult(stock_line, reference, state.angles, state.paths, state.profile, state.ratio,
                           state.layers, state.bed_after, self.diagnostics(records), tuple(state.warnings))

    def correction_table(self, stock_lines, reference_stock_line: float | None = None,
                         matrix: ChargingMatrix | None = None) -> TableRun:
        """Correct the matrix for each of ``stock_lines`` [m] (at most :data:`MAX_TABLE_LINES`),
        vectorised over the stock lines (:func:`burden.model.correction.correct_angles_table`)."""
        started = time.perf_counter()
        furnace = self.config.furnace
        lines = self._checked_stock_lines(_table_lines(stock_lines))
        _, reference, matrix = self._checked(lines[0], reference_stock_line, matrix, "stock_lines[0]")
        if self.correction not in TARGETS:
            raise InvalidInput("scene.correction", f"a correction table needs a closed-form target "
                                                   f"({', '.join(TARGETS)}): {self.correction} matches the charged "
                                                   f"profile at one stock line, a charge at each line of the table")
        rows = matrix.rows()
        search = self.search
        table = correct_angles_table(furnace, self.stream([m for m, _ in rows]), [g.chute_angle for _, g in rows],
                                     lines, reference, self.scene.effects, search, self.scene.numerics.ode_rtol,
                                     self.correction, self.config.tilt_range)
        searched = np.where(np.isin(table.status_code, OFF_TARGET), np.nan, table.residual)
        residual = float(np.nanmax(searched)) if np.isfinite(searched).any() else 0.0
        record = StageRecord("correction", time.perf_counter() - started,
                             {"angle_tolerance_rad": search.tolerance, "max_iterations": float(search.max_iterations),
                              "angle_grid_step_rad": search.grid_step, **self.flight_tolerances()},
                             {"max_falling_point_residual_m": residual, "iterations": float(table.iterations.max()),
                              "converged": float(table.converged.all())})
        return TableRun(table, reference, tuple(m for m, _ in rows), tuple(g for _, g in rows),
                        self.diagnostics((record,)))

    def _checked(self, stock_line: float, reference_stock_line: float | None, matrix: ChargingMatrix | None,
                 name: str = "stock_line") -> tuple[float, float, ChargingMatrix]:
        """The stock line and reference stock line as floats [m], and the matrix of a correction (the
        furnace file's when omitted), after refusing a stock line outside the furnace and its operating
        range, and a matrix the furnace cannot charge."""
        config = self.config
        reference = config.reference_stock_line if reference_stock_line is None else reference_stock_line
        matrix = config.matrix if matrix is None else matrix
        _check_type("matrix", matrix, ChargingMatrix, "a furnace file's is FurnaceConfig.matrix")
        stock_line = self._check_stock_line(stock_line, name)
        reference = self._check_stock_line(reference, "reference_stock_line")
        config.check_matrix(matrix)
        return stock_line, reference, matrix

    def check_stock_line_in_furnace(self, depth: float, name: str = "stock_line", operating: bool = False) -> float:
        """A stock line [m] as a Python float (a numpy float32 would carry its precision through the
        model); refused if it is not a number, or lies outside the furnace, with the unit slip it likely
        is: well past the stack's bottom, or past the operating range for a caller that keeps to it."""
        depth = _number(depth, name, "a depth [m]")
        deep_end = None if operating else self.config.furnace.bottom_depth
        check_stock_line(self.config.furnace, depth, name, self.config.stock_line_slip(depth, deep_end))
        return depth

    def _check_stock_line(self, depth: float, name: str) -> float:
        """A stock line [m] as a float, refused outside the furnace or its operating range."""
        depth = self.check_stock_line_in_furnace(depth, name, operating=True)
        self.config.check_operating_stock_line(depth, name)
        return depth

    def _checked_stock_lines(self, lines: list) -> np.ndarray:
        """A table's stock lines [m] as floats, each refused as :meth:`_check_stock_line` refuses one, named
        by its place (every one refused: :class:`InvalidInputs` where there are several), checked as one
        array where every one is a number in range."""
        if all(map(_is_number_type, set(map(type, lines)))):
            with contextlib.suppress(OverflowError):  # an int too large for a float, named below
                depths = np.array(lines, dtype=float)
                config = self.config
                if np.logical_and.reduce(inside_furnace(config.furnace, depths) & config.in_operating_range(depths)):
                    return depths
        checked, refused = [], []
        for i, line in enumerate(lines):
            try:
                checked.append(self._check_stock_line(line, f"stock_lines[{i}]"))
            except InvalidInput as exc:
                refused.append(exc)
        if refused:
            raise refused[0] if len(refused) == 1 else InvalidInputs(refused)
        return np.array(checked)

    def _checked_batch(self, batch, name: str) -> tuple[str, float]:
        """A ``(material, mass [kg])`` pair of :meth:`run`'s batches, the mass a float within the
        furnace file's band."""
        if isinstance(batch, str) or not isinstance(batch, Sequence) or len(batch) != 2:
            raise InvalidInput(name, f"expected a (material, mass [kg]) pair, got {shown(batch)}")
        material, mass = batch[0], _number(batch[1], f"{name}.mass", "a mass [kg]")
        self.config.check_batch_mass(material, mass, f"{name}.mass")
        return material, mass

    def flight_tolerances(self) -> dict[str, float]:
        tolerances = {"flight_crossing_time_tolerance": landing_models.TIME_TOLERANCE}
        if self.scene.effects.coriolis:
            tolerances["ode_rtol"] = self.scene.numerics.ode_rtol
        return tolerances

    def plans(self, state: RunState) -> list[BatchPlan]:
        """The plan of every batch of the run, from the correction stage's gears."""
        config, effects = self.config, self.scene.effects
        plans = []
        for material, mass in charge_batches(state.matrix, config.batch_mass, state.batches):
            corrected = [a for a in state.angles if a.material == material]
            plans.append(plan_batch(config.furnace, config.material(material), state.matrix.gears[material],
                                    [a.corrected_angle for a in corrected], [a.falling_point for a in corrected],
                                    [a.status for a in corrected], mass, state.stock_line, effects,
                                    self.scene.numerics.ode_rtol))
        return plans

    def warmed_bed(self, state: RunState, plans: Sequence[BatchPlan]) -> tuple[WarmUp, bool]:
        """A fresh bed warmed up by ``numerics.warmup_charges`` charges of ``plans``, and whether it
        was kept from an earlier run of the same what-if."""
        key = (state.stock_line, state.reference_stock_line, tuple(state.matrix.rows()),
               tuple((p.material.name, p.mass) for p in plans))
        with self._lock:
            if key in self._warm_beds:
                self._warm_beds.move_to_end(key)
                return self._warm_beds[key], True
        numerics = self.scene.numerics
        warmed = warm_up(self.config.furnace, plans, state.stock_line, numerics.grid_cells,
                         numerics.warmup_charges, self.config.memory_depth, numerics.volume_tolerance)
        with self._lock:
            self._warm_beds[key] = warmed
            while len(self._warm_beds) > WARM_BEDS_KEPT:
                self._warm_beds.popitem(last=False)
        return warmed, False


_GEAR_COLUMNS = ("nominal_angle", "corrected_angle", "falling_point", "reference_falling_point", "target_falling_point",
                 "wall_collision", "collision_depth", "attenuation_extrapolated", "residual")
"""The fields of :class:`burden.model.correction.Corrections` a :class:`GearAngle` reads, in its order."""


def _gear_angles(rows, c: Corrections) -> tuple[GearAngle, ...]:
    """One :class:`GearAngle` per ``(material, gear)`` row of a correction."""
    columns = zip(*map(c.values, _GEAR_COLUMNS), c.status)
    return tuple(GearAngle(material, gear.number, gear.rings, nominal, corrected, falling, reference, target, collision,
                           depth, extrapolated, residual, status, _gear_warnings(extrapolated, status, collision))
                 for (material, gear), (nominal, corrected, falling, reference, target, collision, depth, extrapolated,
                                        residual, status) in zip(rows, columns))


def _gear_warnings(extrapolated: bool, status: str, collision: bool) -> tuple[str, ...]:
    """The warning kinds of a gear, in the order of :meth:`GearAngle.warned`'s sentences."""
    if not (extrapolated or collision or status == "at_tilt_limit"):
        return ()
    kinds = (("attenuation_extrapolated", extrapolated), ("at_tilt_limit", status == "at_tilt_limit"),
             ("wall_collision", collision))
    return tuple(kind for kind, on in kinds if on)


__all__ = ["OUTPUTS", "PRESETS", "STAGES", "STATUS_NAMES", "WARNINGS", "BurdenChain", "ChainResult",
           "Diagnostics", "GearAngle", "Numerics", "RunState", "RunWarning", "Scene", "Stage", "StageRecord",
           "TableRun", "TrajectoryPath", "TrajectoryRun", "changed_effects", "stages_for"]

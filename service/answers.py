"""Answer models of the REST service, the CLI's ``--json`` and the dump log: one description of each answer.

Every key an answer can hold is declared here; answers forbid any other (so the OpenAPI schema
documents every key sent, and a key the code adds without declaring it fails the tests). Units
are in the field names. Numbers are finite or ``null``: a ``null`` has a ``status`` beside it
that says why. :mod:`burden.service.present` builds these models from the model's results.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from burden.model.correction import CORRECTIONS, GEAR_STATUS_NAMES
from burden.model.effects import ATTENUATION_MODELS, LANDINGS, ROTATION_TERMS
from burden.model.materials import LAYER_KINDS
from burden.model.scene import PRESETS, STAGES, WARNINGS
from burden.model.trajectory import STATUS_NAMES

from .schemas import names

Number = Annotated[float, Field(allow_inf_nan=False)]
Nullable = Number | None
Kind = Literal[LAYER_KINDS]


class Answer(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GearAnswer(Answer):
    """The correction of one gear."""

    material: str
    gear: int
    rings: int
    angle_deg: Number = Field(description="The nominal angle [deg] from the vertical.")
    corrected_angle_deg: Nullable = Field(description="null where the stream cannot reach the burden")
    falling_point_m: Nullable = Field(description="At the corrected angle and the measured stock line; with "
                                                  "wall_collision, the wall's radius where the stream runs down it.")
    reference_falling_point_m: Nullable = Field(description="L: nominal angle, reference stock line, of the free "
                                                            "flight (without the wall), which the correction works "
                                                            "on.")
    target_falling_point_m: Nullable = Field(description="L': the target of the scene's correction for the free "
                                                         "flight (Eq. 12 by default; for ratio_profile the falling "
                                                         "point matched; 0 on the axis). With wall_collision it "
                                                         "lies beyond the wall, where falling_point_m is not.")
    wall_collision: bool
    collision_depth_m: Nullable
    attenuation_extrapolated: bool = Field(description="k used outside its fitted 20-45 deg (Eqs. 9-11).")
    residual_m: Nullable = Field(description="|L(alpha') - L'| of the free flight, reached by the root search.")
    status: names(GEAR_STATUS_NAMES)
    warnings: list[names(WARNINGS)] = Field(description="What an operator should look at for this gear; the "
                                                        "answer's warnings say it in words.")


class WarningAnswer(Answer):
    """Something an operator should see: the answer stands, but look at this."""

    kind: names(WARNINGS)
    message: str
    material: str | None = Field(description="The gear's material, when a gear is concerned.")
    gear: int | None = None


class Points(Answer):
    r_m: list[Nullable]
    z_m: list[Nullable]


class TrajectoryResult(Answer):
    """One chute angle's trajectory (paper Eqs. 1-3)."""

    angle_deg: Number
    falling_point_m: Nullable = Field(description="The wall radius after a wall collision.")
    wall_collision: bool
    collision_depth_m: Nullable
    status: names(STATUS_NAMES)
    free_falling_point_m: Nullable = Field(description="Where the free flight meets the landing, ignoring the wall.")
    landing_depth_m: Nullable
    impact_speed_m_s: Nullable = Field(description="v_b, on the chute.")
    attenuation: Nullable = Field(description="k of Eq. 1.")
    attenuation_extrapolated: bool
    speed_after_impact_m_s: Nullable = Field(description="v1 of Eq. 1.")
    effective_length_m: Nullable = Field(description="l_beta.")
    tip_speed_m_s: Nullable = Field(description="v2 of Eq. 2.")
    fall_time_s: Nullable
    points: Points | None = Field(None, description="Present when the request asked for points.")


class GearPath(Answer):
    """The points of one gear's stream at its corrected angle, from the impact on the chute."""

    material: str
    gear: int
    r_m: list[Nullable]
    z_m: list[Nullable]


class ModelsAnswer(Answer):
    """The preset, every effect and the chute-angle correction the run used."""

    preset: names(PRESETS)
    correction: names(CORRECTIONS)
    initial_velocity: bool
    attenuation: names(ATTENUATION_MODELS)
    constant_k: Number
    chute_rotation: names(ROTATION_TERMS)
    coriolis: bool
    landing: names(LANDINGS)


class StageTolerances(Answer):
    """The tolerances a stage ran with; a stage reports only its own."""

    angle_tolerance_rad: Nullable = None
    max_iterations: Nullable = None
    angle_grid_step_rad: Nullable = None
    flight_crossing_time_tolerance: Nullable = None
    ode_rtol: Nullable = None
    volume_tolerance: Nullable = None
    grid_cells: Nullable = None
    warmup_charges: Nullable = None
    heap_iteration_cap: Nullable = None
    min_coke_thickness_m: Nullable = None
    memory_depth_m: Nullable = None
    match_tolerance: Nullable = Field(None, description="ftol and xtol of the ratio_profile least squares.")
    match_diff_step: Nullable = Field(None, description="Its finite-difference step, relative to parameters in [0, 1].")


class StageResiduals(Answer):
    """The residuals a stage reached; a stage reports only its own."""

    max_falling_point_residual_m: Nullable = None
    iterations: Nullable = None
    converged: Nullable = Field(None, description="1 when every gear's root search met its tolerance.")
    max_volume_residual: Nullable = None
    charge_volume_residual_m3: Nullable = None
    max_heap_iterations: Nullable = None
    descent_m3: Nullable = None
    stock_line_shortfall_m: Nullable = None
    warmup_surface_change_m: Nullable = None
    warmup_reused: Nullable = Field(None, description="1 when the warmed-up bed of the same what-if was reused.")
    undefined_ore_to_coke_points: Nullable = None
    layers_kept: Nullable = None
    layers_dropped: Nullable = None
    match_iterations: Nullable = Field(None, description="ratio_profile: Jacobian evaluations of the least squares.")
    charge_evaluations: Nullable = Field(None, description="ratio_profile: steady-state charges evaluated.")
    ore_fraction_rms_start: Nullable = Field(None, description="ratio_profile: RMS ore-fraction distance from the "
                                                               "reference profile at the path-line start.")
    ore_fraction_rms: Nullable = Field(None, description="ratio_profile: the same at the answer.")
    match_converged: Nullable = Field(None, description="1 when the match stopped on its tolerance.")


class StageAnswer(Answer):
    name: Literal[tuple(stage.name for stage in STAGES)]
    seconds: Nullable
    tolerances: StageTolerances
    residuals: StageResiduals


class DiagnosticsAnswer(Answer):
    """The models used and each stage that ran (and only those), in order."""

    models: ModelsAnswer
    stages: list[StageAnswer]


class SurfaceAnswer(Answer):
    """A burden surface or layer boundary: radius rising from the axis, and depth."""

    r_m: list[Nullable]
    z_m: list[Nullable]


class DescentAnswer(Answer):
    volume_m3: Nullable
    stock_line_m: Nullable
    surface_depth_m: Nullable
    shortfall_m: Nullable


class RingAnswer(Answer):
    """One heap as laid (the revolutions of a gear with a fixed falling point form one)."""

    gear: int
    angle_deg: Nullable
    falling_point_m: Nullable
    apex_depth_m: Nullable
    volume_m3: Nullable
    volume_residual: Nullable
    iterations: int
    rings: int


class BatchAnswer(Answer):
    material: str
    kind: Kind
    mass_kg: Nullable
    volume_m3: Nullable
    laid_volume_m3: Nullable
    descent: DescentAnswer
    rings: list[RingAnswer]


class ProfileAnswer(Answer):
    """The burden profile of a charge (paper Sect. 2.1.2)."""

    stock_line_m: Nullable
    surface_before: SurfaceAnswer
    surface: SurfaceAnswer
    warmup_charges: int
    volume_tolerance: Nullable
    max_volume_residual: Nullable
    batches: list[BatchAnswer]


class RatioProfileAnswer(Answer):
    """The radial ore/coke distribution of the charge on top (paper Figs. 12d, 13b, 13d)."""

    r_m: list[Nullable]
    r_over_R: list[Nullable]
    fractional_radius: list[Nullable] = Field(description="r/r_w(z) on the charge's top surface.")
    ore_fraction: list[Nullable] = Field(description="t_o/(t_o + t_c); null where no burden lies.")
    ore_to_coke: list[Nullable] = Field(description="t_o/t_c; null where the coke is thinner than the minimum.")
    ore_thickness_m: list[Nullable]
    coke_thickness_m: list[Nullable]
    min_coke_thickness_m: Nullable
    ore_material: str
    coke_material: str


class LayerAnswer(Answer):
    material: str
    kind: Kind
    volume_m3: Nullable


class DroppedVolume(Answer):
    ore: Nullable
    coke: Nullable


class LayersAnswer(Answer):
    """The layers kept in the furnace, oldest first, and their boundaries (base first)."""

    layers: list[LayerAnswer]
    boundaries: list[SurfaceAnswer]
    dropped_layers: int
    dropped_volume_m3: DroppedVolume
    memory_depth_m: Nullable


class TrajectoryAnswer(Answer):
    material: str
    stock_line_m: Number
    results: list[TrajectoryResult]
    warnings: list[WarningAnswer]
    diagnostics: DiagnosticsAnswer


class CorrectionAnswer(Answer):
    """Corrected gears, and each output the scene asked for (a key per output, absent otherwise)."""

    stock_line_m: Number
    reference_stock_line_m: Number
    gears: list[GearAnswer]
    trajectories: list[GearPath] | None = None
    profile: ProfileAnswer | None = None
    ratio_profile: RatioProfileAnswer | None = Field(None, description="null when no ore layer lies on coke.")
    layers: LayersAnswer | None = None
    warnings: list[WarningAnswer]
    diagnostics: DiagnosticsAnswer


class GearColumn(Answer):
    """One gear of a correction table: its corrected angle at each of the table's stock lines."""

    material: str
    gear: int
    rings: int
    angle_deg: Number = Field(description="The nominal angle [deg].")
    corrected_angle_deg: list[Nullable] = Field(description="Aligned with stock_lines_m; null where the stream "
                                                            "cannot reach the burden (see status).")
    target_falling_point_m: list[Nullable] = Field(description="L' at each stock line; the corrected angle lands "
                                                               "there to the search's tolerance.")
    status: list[names(GEAR_STATUS_NAMES)]


class CorrectionTableAnswer(Answer):
    """Corrected angles per gear across stock lines: a lookup table for a level-2 system or a PLC."""

    stock_lines_m: list[Number]
    reference_stock_line_m: Number
    gears: list[GearColumn]
    diagnostics: DiagnosticsAnswer


class DumpAnswer(Answer):
    dump_id: str
    seq: int = Field(description="Position in the dump log.")
    material: Kind
    stock_line_m: Number
    batch_mass_kg: Number
    measured_at: str | None
    logged_at: str
    gears: list[GearAnswer]
    ratio_profile: RatioProfileAnswer | None = Field(description="After an ore dump laid on coke; else null.")
    warnings: list[WarningAnswer]
    diagnostics: DiagnosticsAnswer


class DumpSummary(Answer):
    seq: int
    dump_id: str
    material: Kind
    stock_line_m: Number
    batch_mass_kg: Number
    measured_at: str | None
    logged_at: str


class DumpListItem(DumpSummary):
    voided: bool = Field(description="Declared void: logged, but not in the burden state.")


class DumpList(Answer):
    dumps: list[DumpListItem]
    next_before: int | None = Field(description="Pass as `before` for the next (older) page; null at the end.")


class GearRowAnswer(Answer):
    gear: int
    angle_deg: Number
    rings: int


class LoggedRequest(Answer):
    """A dump's request as it was validated and logged."""

    dump_id: str
    material: Kind
    stock_line_m: Number
    batch_mass_kg: Number
    matrix: list[GearRowAnswer]
    measured_at: str | None


class VoidAnswer(Answer):
    """A void record: the dump stays in the log, and the burden state is rebuilt without it."""

    dump_id: str
    seq: int = Field(description="The void dump's position in the log.")
    reason: str
    voided_at: str


class DumpDetail(Answer):
    seq: int
    dump_id: str
    logged_at: str
    request: LoggedRequest
    answer: DumpAnswer
    void: VoidAnswer | None = Field(description="The void record, when the dump is void; else null.")


class StateAnswer(Answer):
    dumps_logged: int = Field(description="Dumps in the log, void ones included.")
    dumps_voided: int = Field(description="Dumps declared void: in the log, not in the burden state.")
    last_seq: int = Field(description="The log's last dump, void or not.")
    last_dump_id: str | None = Field(description="The last dump charged (not void): the state is the bed after it.")
    state_key: str = Field(description="Fingerprint of what the burden state depends on.")
    surface: SurfaceAnswer
    layers: LayersAnswer


class HealthAnswer(Answer):
    status: Literal["ok"]


class FaultAnswer(Answer):
    """A fault of the dump log's storage, since when and why."""

    kind: Literal["storage_fault", "log_corrupt"] = Field(description="storage_fault lasts until a dump commits "
                                                                      "again; log_corrupt until a restart.")
    reason: str
    since: str = Field(description="When the fault began (UTC, ISO 8601).")


class SkippedRow(Answer):
    seq: int
    reason: str


class ReplayAnswer(Answer):
    """What rebuilding the burden state from the log at start used and skipped."""

    from_seq: int = Field(description="The snapshot the replay started from (0: from the first dump).")
    replayed: int = Field(description="Logged dumps laid on the bed by the replay.")
    rows_skipped: int = Field(description="Logged dumps the replay could not use (no longer valid, or refused "
                                          "by the model): the state lacks them.")
    skipped: list[SkippedRow] = Field(description="The first 20 skipped rows and why.")
    snapshots_refused: list[int] = Field(description="Snapshots (by seq) that did not parse; an older one was used.")


class ReadyAnswer(Answer):
    status: Literal["ready", "not_ready"]
    database: str
    revision: str | None
    head: str
    dumps_logged: int | None
    fault: FaultAnswer | None = Field(description="The storage fault that makes the service not ready, if any.")
    replay: ReplayAnswer


class GeometryAnswer(Answer):
    throat_diameter_m: Number
    throat_height_m: Number
    stack_angle_deg: Number
    stack_height_m: Number
    stock_rod_radius_m: Number


class ChuteAnswer(Answer):
    length_m: Number
    offset_m: Number
    tip_clearance_m: Number
    valve_height_m: Number
    speed_rpm: Number
    gears: list[int] = Field(description="The chute's gears, outermost first.")
    tilt_range_deg: list[Number] = Field(description="The chute's mechanical tilt range, from the vertical.")
    contact_angle_deg: Number = Field(description="atan(e/l): below it the stream misses the chute.")


class FeederAnswer(Answer):
    throttle_opening_deg: Number
    pipe_diameter_mm: Number


class ChargingAnswer(Answer):
    reference_stock_line_m: Number
    correction: names(CORRECTIONS) = Field(description="The correction a scene that names none uses.")
    stock_line_range_m: list[Number] = Field(description="Operating stock lines: corrections and dumps outside "
                                                         "are refused.")
    batch_mass_band: list[Number] = Field(description="A batch must lie within these multiples of its nominal mass.")
    sequence: list[str]
    batch_mass_kg: dict[str, Number]
    gears: dict[str, list[GearRowAnswer]] = Field(description="The nominal matrix, per material.")


class LayerSettings(Answer):
    memory_depth_m: Number


class InitialVelocityFitAnswer(Answer):
    intercept_m_s: Number
    per_opening_m_s_deg: Number
    per_diameter_m_s_mm: Number


class AttenuationFitAnswer(Answer):
    intercept: Number
    per_deg: Number
    fit_range_deg: list[Number]


class ReposeAnswer(Answer):
    inner_deg: Number
    outer_intercept_deg: Number
    outer_per_chute: Number


class MaterialAnswer(Answer):
    kind: Kind
    friction: Number
    bulk_density_kg_m3: Number
    initial_velocity: InitialVelocityFitAnswer = Field(description="Eqs. 5-7 (a blend's weighted mean).")
    attenuation: AttenuationFitAnswer = Field(description="Eqs. 9-11 (a blend's weighted mean).")
    repose: ReposeAnswer


class FurnaceAnswer(Answer):
    name: str
    source: str = Field(description="The furnace file, or 'default' for the paper's furnace.")
    state_key: str = Field(description="Fingerprint of what the burden state depends on.")
    gravity_m_s2: Number
    geometry: GeometryAnswer
    chute: ChuteAnswer
    feeder: FeederAnswer
    charging: ChargingAnswer
    layers: LayerSettings
    materials: dict[str, MaterialAnswer]
    geometric_stock_line_range_m: list[Number] = Field(
        description="A trajectory's stock line must lie in (low, high]: from the chute's suspension point to the "
                    "stack bottom. Corrections and dumps keep to charging.stock_line_range_m.")


class ErrorItem(Answer):
    field: str = Field(description="The request field concerned, as a dotted path ('body' for the whole body).")
    reason: str
    type: str
    loc: list[str | int] | None = Field(None, description="Where request validation found the problem.")
    model_field: str | None = Field(None, description="The model's name of the field, where the model refused it.")
    valid: list[str] | None = Field(None, description="The valid names, where a name was not known.")
    differing: list[str] | None = Field(None, description="The fields that differ from the logged body (409).")
    since: str | None = Field(None, description="When a fault of the service began (503; UTC, ISO 8601).")
    retry_after_s: int | None = Field(None, description="As the Retry-After header (503), where a retry can help.")
    fields: list[str] | None = Field(None, description="The fields a what-if's cost comes from (422 too_costly).")
    cost: float | None = Field(None, description="The estimated cost of the what-if (about ms of CPU).")
    limit: float | None = Field(None, description="The cap the cost is over (BURDEN_WHATIF_MAX_COST).")


class ErrorAnswer(Answer):
    detail: list[ErrorItem]
    request_id: str | None = None

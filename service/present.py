"""The model's results as answer models (:mod:`burden.service.answers`), in degrees, metres, seconds.

One mapping, used by the web service, the dump log and the CLI's ``--json``, so that they never
disagree. Every float passes through :func:`finite`: NaN and infinities become ``null``; the
status beside a null says why. Gear rows are converted between the wire's degrees and the
model's radians by :mod:`burden.service.matrix`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, is_dataclass

import numpy as np

from burden.model.charging import BatchRecord, ChargeProfile, Ring
from burden.model.descent import LayerStructure, layer_structure
from burden.model.furnace_file import FurnaceConfig
from burden.model.landing import BurdenSurface
from burden.model.materials import Material
from burden.model.ratio import RatioProfile
from burden.model.scene import (
    ChainResult,
    Diagnostics,
    GearAngle,
    RunWarning,
    StageRecord,
    TableRun,
    TrajectoryRun,
)

from . import answers
from .matrix import ECHO_DIGITS, echo_degrees, to_rows


def finite(value) -> float | None:
    """A float, or ``None`` for NaN, infinities and ``None``."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def degrees(value) -> float | None:
    value = finite(value)
    return None if value is None else math.degrees(value)


def finite_list(values) -> list[float | None]:
    return [finite(v) for v in np.asarray(values, dtype=float).ravel()]


def gear_angle(g: GearAngle) -> answers.GearAnswer:
    return answers.GearAnswer(
        material=g.material, gear=g.gear, rings=g.rings, angle_deg=echo_degrees(g.chute_angle),
        corrected_angle_deg=degrees(g.corrected_angle), falling_point_m=finite(g.falling_point),
        reference_falling_point_m=finite(g.reference_falling_point),
        target_falling_point_m=finite(g.target_falling_point), wall_collision=g.wall_collision,
        collision_depth_m=finite(g.collision_depth), attenuation_extrapolated=g.attenuation_extrapolated,
        residual_m=finite(g.residual), status=g.status, warnings=list(g.warnings))


def warnings(said: Iterable[RunWarning]) -> list[answers.WarningAnswer]:
    return [answers.WarningAnswer(kind=w.kind, message=w.message, material=w.material, gear=w.gear) for w in said]


def trajectory_answer(run: TrajectoryRun, with_points: bool = False) -> answers.TrajectoryAnswer:
    t = run.trajectories
    results = []
    for i, status in enumerate(t.status):
        row = answers.TrajectoryResult(
            angle_deg=echo_degrees(t.chute_angle[i]), falling_point_m=finite(t.falling_point[i]),
            wall_collision=bool(t.wall_collision[i]), collision_depth_m=finite(t.collision_depth[i]), status=status,
            free_falling_point_m=finite(t.free_falling_point[i]), landing_depth_m=finite(t.landing_depth[i]),
            impact_speed_m_s=finite(t.impact_speed[i]), attenuation=finite(t.attenuation[i]),
            attenuation_extrapolated=bool(t.attenuation_extrapolated[i]),
            speed_after_impact_m_s=finite(t.speed_after_impact[i]),
            effective_length_m=finite(t.effective_length[i]), tip_speed_m_s=finite(t.tip_speed[i]),
            fall_time_s=finite(t.fall_time[i]))
        if with_points:
            row.points = answers.Points(r_m=finite_list(run.radius[i]), z_m=finite_list(run.depth[i]))
        results.append(row)
    return answers.TrajectoryAnswer(material=run.material, stock_line_m=run.stock_line, results=results,
                                    warnings=warnings(run.warnings), diagnostics=diagnostics(run.diagnostics))


def _stage(s: StageRecord) -> answers.StageAnswer:
    return answers.StageAnswer(
        name=s.name, seconds=finite(s.seconds),
        tolerances=answers.StageTolerances(**{k: finite(v) for k, v in s.tolerances.items()}),
        residuals=answers.StageResiduals(**{k: finite(v) for k, v in s.residuals.items()}))


def diagnostics(d: Diagnostics) -> answers.DiagnosticsAnswer:
    return answers.DiagnosticsAnswer(models=answers.ModelsAnswer(preset=d.preset, correction=d.correction,
                                                                 **vars(d.effects)),
                                     stages=[_stage(s) for s in d.stages])


def correction_answer(result: ChainResult, outputs) -> answers.CorrectionAnswer:
    """The answer to a correction (``/v1/corrections``, ``burden correct`` and ``burden charge``):
    the gears, and a key for each of ``outputs`` beyond the angles."""
    answer = answers.CorrectionAnswer(stock_line_m=result.stock_line,
                                      reference_stock_line_m=result.reference_stock_line,
                                      gears=[gear_angle(g) for g in result.angles],
                                      warnings=warnings(result.warnings), diagnostics=diagnostics(result.diagnostics))
    if "trajectories" in outputs:
        answer.trajectories = [answers.GearPath(material=p.material, gear=p.gear, r_m=finite_list(p.radius),
                                                z_m=finite_list(p.depth)) for p in result.trajectories]
    if "profile" in outputs:
        answer.profile = profile(result.profile)
    if "ratio_profile" in outputs:
        answer.ratio_profile = ratio_profile(result.ratio_profile)
    if "layers" in outputs:
        answer.layers = layers(result.layers)
    return answer


def correction_table(run: TableRun) -> answers.CorrectionTableAnswer:
    """A correction table, one column per gear aligned with the stock lines."""
    table, status = run.corrections, run.corrections.status
    columns = [answers.GearColumn(material=m, gear=g.number, rings=g.rings, angle_deg=echo_degrees(g.chute_angle),
                                  corrected_angle_deg=[degrees(a) for a in table.corrected_angle[:, j]],
                                  target_falling_point_m=finite_list(table.target_falling_point[:, j]),
                                  status=[row[j] for row in status])
               for j, (m, g) in enumerate(zip(run.materials, run.gears))]
    return answers.CorrectionTableAnswer(stock_lines_m=table.stock_line.tolist(),
                                         reference_stock_line_m=run.reference_stock_line, gears=columns,
                                         diagnostics=diagnostics(run.diagnostics))


def dump_answer(logged: answers.DumpSummary, result: ChainResult, said=()) -> answers.DumpAnswer:
    """The answer to a logged dump (stored with it, and given again to a retry); ``said`` adds the
    dump log's own warnings to the run's."""
    return answers.DumpAnswer(**logged.model_dump(), gears=[gear_angle(g) for g in result.angles],
                              ratio_profile=ratio_profile(result.ratio_profile),
                              warnings=warnings((*result.warnings, *said)), diagnostics=diagnostics(result.diagnostics))


def state_answer(view, config: FurnaceConfig, state_key: str) -> answers.StateAnswer:
    """The furnace's burden state (``/v1/state``) from the state's view
    (:class:`burden.service.state.StateView`)."""
    bed = view.bed
    return answers.StateAnswer(dumps_logged=view.dumps_logged, dumps_voided=view.dumps_voided,
                               last_seq=view.last_seq, last_dump_id=view.last_dump_id, state_key=state_key,
                               surface=surface(bed.surface(config.furnace)),
                               layers=layers(layer_structure(bed, config.furnace, config.memory_depth)))


def void_answer(row, void) -> answers.VoidAnswer:
    """A void record of the log, with the dump it voids (``DumpRecord``, ``VoidRecord``)."""
    return answers.VoidAnswer(dump_id=row.dump_id, seq=row.seq, reason=void.reason, voided_at=void.voided_at)


def logged_void(row, void) -> dict | None:
    """A dump's void record as JSON-ready data, as ``GET /v1/dumps/{id}`` and the operator page show
    it; ``None`` when the dump is not void."""
    return None if void is None else void_answer(row, void).model_dump()


def plain(value):
    """Any result dataclass as nested lists and dicts with finite floats (for fingerprints and reports)."""
    if is_dataclass(value):
        return plain(asdict(value))
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [plain(v) for v in value.tolist()]
    if isinstance(value, (float, np.floating)):
        return finite(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def surface(s: BurdenSurface) -> answers.SurfaceAnswer:
    """A burden surface or boundary as radii and depths."""
    return answers.SurfaceAnswer(r_m=finite_list(s.radius), z_m=finite_list(s.depth))


def ring(r: Ring) -> answers.RingAnswer:
    return answers.RingAnswer(gear=r.gear, angle_deg=degrees(r.chute_angle), falling_point_m=finite(r.falling_point),
                              apex_depth_m=finite(r.apex_depth), volume_m3=finite(r.volume),
                              volume_residual=finite(r.residual), iterations=r.iterations, rings=r.rings)


def batch(b: BatchRecord) -> answers.BatchAnswer:
    d = b.descent
    return answers.BatchAnswer(
        material=b.material, kind=b.kind, mass_kg=finite(b.mass), volume_m3=finite(b.volume),
        laid_volume_m3=finite(b.laid_volume),
        descent=answers.DescentAnswer(volume_m3=finite(d.volume), stock_line_m=finite(d.stock_line),
                                      surface_depth_m=finite(d.surface_depth), shortfall_m=finite(d.shortfall)),
        rings=[ring(r) for r in b.rings])


def profile(p: ChargeProfile) -> answers.ProfileAnswer:
    return answers.ProfileAnswer(stock_line_m=finite(p.stock_line), surface_before=surface(p.surface_before),
                                 surface=surface(p.surface), warmup_charges=p.warmup_charges,
                                 volume_tolerance=finite(p.volume_tolerance),
                                 max_volume_residual=finite(p.max_residual),
                                 batches=[batch(b) for b in p.batches])


def ratio_profile(r: RatioProfile | None) -> answers.RatioProfileAnswer | None:
    """The radial ore/coke profile of a charge; ``None`` when there is none; null where undefined."""
    if r is None:
        return None
    return answers.RatioProfileAnswer(
        r_m=finite_list(r.radius), r_over_R=finite_list(r.r_over_R), fractional_radius=finite_list(r.fractional_radius),
        ore_fraction=finite_list(r.ore_fraction), ore_to_coke=finite_list(r.ore_to_coke),
        ore_thickness_m=finite_list(r.ore_thickness), coke_thickness_m=finite_list(r.coke_thickness),
        min_coke_thickness_m=finite(r.min_coke_thickness), ore_material=r.ore_material, coke_material=r.coke_material)


def layers(s: LayerStructure) -> answers.LayersAnswer:
    """The layers kept in the furnace, oldest first."""
    return answers.LayersAnswer(
        layers=[answers.LayerAnswer(material=m, kind=k, volume_m3=finite(v))
                for m, k, v in zip(s.materials, s.kinds, s.volume)],
        boundaries=[answers.SurfaceAnswer(r_m=finite_list(r), z_m=finite_list(z)) for r, z in zip(s.radius, s.depth)],
        dropped_layers=s.dropped_layers,
        dropped_volume_m3=answers.DroppedVolume(**{k: finite(v) for k, v in s.dropped_volume.items()}),
        memory_depth_m=finite(s.memory_depth))


def material(m: Material) -> answers.MaterialAnswer:
    v0, k, repose = m.initial_velocity, m.attenuation, m.repose
    return answers.MaterialAnswer(
        kind=m.kind, friction=m.friction, bulk_density_kg_m3=m.bulk_density,
        initial_velocity=answers.InitialVelocityFitAnswer(intercept_m_s=v0.intercept,
                                                          per_opening_m_s_deg=v0.per_opening,
                                                          per_diameter_m_s_mm=v0.per_diameter),
        attenuation=answers.AttenuationFitAnswer(intercept=k.intercept, per_deg=k.per_degree,
                                                 fit_range_deg=[echo_degrees(a) for a in k.fit_range]),
        repose=answers.ReposeAnswer(inner_deg=echo_degrees(repose.inner),
                                    outer_intercept_deg=echo_degrees(repose.outer_intercept),
                                    outer_per_chute=repose.outer_per_chute))


def furnace_answer(config: FurnaceConfig, source: str, state_key: str) -> answers.FurnaceAnswer:
    """The configuration with the furnace file's keys and units (deg, m, mm, rpm, kg)."""
    f, chute, feeder = config.furnace, config.furnace.chute, config.furnace.feeder
    return answers.FurnaceAnswer(
        name=config.name, source=source, state_key=state_key, gravity_m_s2=f.gravity,
        geometry=answers.GeometryAnswer(throat_diameter_m=2 * f.throat_radius, throat_height_m=f.throat_height,
                                        stack_angle_deg=echo_degrees(f.stack_angle), stack_height_m=f.stack_height,
                                        stock_rod_radius_m=f.stock_rod_radius),
        chute=answers.ChuteAnswer(length_m=chute.length, offset_m=chute.offset, tip_clearance_m=chute.tip_clearance,
                                  valve_height_m=chute.valve_height,
                                  speed_rpm=round(chute.rotation_speed * 60 / (2 * math.pi), ECHO_DIGITS),
                                  gears=list(config.gears), tilt_range_deg=[echo_degrees(a) for a in config.tilt_range],
                                  contact_angle_deg=echo_degrees(chute.contact_angle)),
        feeder=answers.FeederAnswer(throttle_opening_deg=echo_degrees(feeder.throttle_opening),
                                    pipe_diameter_mm=feeder.pipe_diameter * 1000.0),
        charging=answers.ChargingAnswer(reference_stock_line_m=config.reference_stock_line,
                                        correction=config.correction,
                                        stock_line_range_m=list(config.stock_line_range),
                                        batch_mass_band=list(config.batch_mass_band),
                                        sequence=list(config.matrix.sequence), batch_mass_kg=dict(config.batch_mass),
                                        gears={m: to_rows(gears) for m, gears in config.matrix.gears.items()}),
        layers=answers.LayerSettings(memory_depth_m=config.memory_depth),
        materials={name: material(m) for name, m in config.materials.items()},
        geometric_stock_line_range_m=[round(d, ECHO_DIGITS) for d in (chute.suspension_depth, f.bottom_depth)])

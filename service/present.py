"""Model results as JSON-ready dicts in the units people read: degrees, metres, seconds.

One mapping, used by the CLI's ``--json`` and by the web service, so the two never disagree.
Every float passes through :func:`finite`: NaN and infinities become ``null``; the status beside
a null says why.
"""

from __future__ import annotations

import math
from dataclasses import asdict, is_dataclass

import numpy as np

from burden.model.scene import Diagnostics, GearAngle, TrajectoryRun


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


def gear_angle(g: GearAngle) -> dict:
    return {
        "material": g.material,
        "gear": g.gear,
        "rings": g.rings,
        "angle_deg": degrees(g.chute_angle),
        "corrected_angle_deg": degrees(g.corrected_angle),
        "falling_point_m": finite(g.falling_point),
        "reference_falling_point_m": finite(g.reference_falling_point),
        "target_falling_point_m": finite(g.target_falling_point),
        "wall_collision": g.wall_collision,
        "collision_depth_m": finite(g.collision_depth),
        "attenuation_extrapolated": g.attenuation_extrapolated,
        "residual_m": finite(g.residual),
        "status": g.status,
    }


def trajectory_results(run: TrajectoryRun, with_points: bool = False) -> list[dict]:
    t = run.trajectories
    rows = []
    for i, status in enumerate(t.status):
        row = {
            "angle_deg": degrees(t.chute_angle[i]),
            "falling_point_m": finite(t.falling_point[i]),
            "wall_collision": bool(t.wall_collision[i]),
            "collision_depth_m": finite(t.collision_depth[i]),
            "status": status,
            "free_falling_point_m": finite(t.free_falling_point[i]),
            "landing_depth_m": finite(t.landing_depth[i]),
            "impact_speed_m_s": finite(t.impact_speed[i]),
            "attenuation": finite(t.attenuation[i]),
            "attenuation_extrapolated": bool(t.attenuation_extrapolated[i]),
            "speed_after_impact_m_s": finite(t.speed_after_impact[i]),
            "effective_length_m": finite(t.effective_length[i]),
            "tip_speed_m_s": finite(t.tip_speed[i]),
            "fall_time_s": finite(t.fall_time[i]),
        }
        if with_points:
            row["points"] = {"r_m": finite_list(run.radius[i]), "z_m": finite_list(run.depth[i])}
        rows.append(row)
    return rows


def diagnostics(d: Diagnostics) -> dict:
    return {
        "models": dict(d.models),
        "stages": [
            {
                "name": s.name,
                "seconds": finite(s.seconds),
                "tolerances": {k: finite(v) for k, v in s.tolerances.items()},
                "residuals": {k: finite(v) for k, v in s.residuals.items()},
            }
            for s in d.stages
        ],
    }


def plain(value):
    """Any result dataclass as nested lists and dicts with finite floats (for ``--json`` dumps)."""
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


def surface(s) -> dict:
    """A burden surface or boundary (:class:`burden.model.landing.BurdenSurface`) as radii and depths."""
    return {"r_m": finite_list(s.radius), "z_m": finite_list(s.depth)}


def ring(r) -> dict:
    return {
        "gear": r.gear,
        "angle_deg": degrees(r.chute_angle),
        "falling_point_m": finite(r.falling_point),
        "apex_depth_m": finite(r.apex_depth),
        "volume_m3": finite(r.volume),
        "volume_residual": finite(r.residual),
        "iterations": r.iterations,
        "rings": r.rings,
    }


def batch(b) -> dict:
    """One batch as charged (:class:`burden.model.charging.BatchRecord`)."""
    d = b.descent
    return {
        "material": b.material,
        "kind": b.kind,
        "mass_kg": finite(b.mass),
        "volume_m3": finite(b.volume),
        "laid_volume_m3": finite(b.laid_volume),
        "descent": {"volume_m3": finite(d.volume), "stock_line_m": finite(d.stock_line),
                    "surface_depth_m": finite(d.surface_depth), "shortfall_m": finite(d.shortfall)},
        "rings": [ring(r) for r in b.rings],
    }


def profile(p) -> dict:
    """The burden profile of a charge (:class:`burden.model.charging.ChargeProfile`)."""
    return {
        "stock_line_m": finite(p.stock_line),
        "surface_before": surface(p.surface_before),
        "surface": surface(p.surface),
        "warmup_charges": p.warmup_charges,
        "volume_tolerance": finite(p.volume_tolerance),
        "max_volume_residual": finite(p.max_residual),
        "batches": [batch(b) for b in p.batches],
    }


def ratio_profile(r) -> dict:
    """The radial ore/coke profile of a charge (:class:`burden.model.ratio.RatioProfile`); null where undefined."""
    return {
        "r_m": finite_list(r.radius),
        "r_over_R": finite_list(r.r_over_R),
        "fractional_radius": finite_list(r.fractional_radius),
        "ore_fraction": finite_list(r.ore_fraction),
        "ore_to_coke": finite_list(r.ore_to_coke),
        "ore_thickness_m": finite_list(r.ore_thickness),
        "coke_thickness_m": finite_list(r.coke_thickness),
        "min_coke_thickness_m": finite(r.min_coke_thickness),
        "ore_material": r.ore_material,
        "coke_material": r.coke_material,
    }


def layers(s) -> dict:
    """The layers kept in the furnace (:class:`burden.model.descent.LayerStructure`), oldest first."""
    return {
        "layers": [{"material": m, "kind": k, "volume_m3": finite(v)}
                   for m, k, v in zip(s.materials, s.kinds, s.volume)],
        "boundaries": [{"r_m": finite_list(r), "z_m": finite_list(z)} for r, z in zip(s.radius, s.depth)],
        "dropped_layers": s.dropped_layers,
        "dropped_volume_m3": {k: finite(v) for k, v in s.dropped_volume.items()},
        "memory_depth_m": finite(s.memory_depth),
    }

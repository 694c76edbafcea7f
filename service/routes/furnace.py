"""GET /v1/furnace: the furnace configuration in use, in the units of the furnace file."""

from __future__ import annotations

import math

from fastapi import APIRouter, Request

from burden.model.furnace_file import FurnaceConfig
from burden.model.materials import Material

from ..schemas import FurnaceAnswer

router = APIRouter(tags=["furnace"])


def gear_rows(gears) -> list[dict]:
    return [{"gear": g.number, "angle_deg": math.degrees(g.chute_angle), "rings": g.rings} for g in gears]


def material_table(m: Material) -> dict:
    v0, k, repose = m.initial_velocity, m.attenuation, m.repose
    return {
        "kind": m.kind, "friction": m.friction, "bulk_density_kg_m3": m.bulk_density,
        "initial_velocity": {"intercept_m_s": v0.intercept, "per_opening_m_s_deg": v0.per_opening,
                             "per_diameter_m_s_mm": v0.per_diameter},
        "attenuation": {"intercept": k.intercept, "per_deg": k.per_degree,
                        "fit_range_deg": [math.degrees(a) for a in k.fit_range]},
        "repose": {"inner_deg": math.degrees(repose.inner), "outer_intercept_deg": math.degrees(repose.outer_intercept),
                   "outer_per_chute": repose.outer_per_chute},
    }


def furnace_document(config: FurnaceConfig, source: str, state_key: str) -> dict:
    """The configuration with the furnace file's keys and units (deg, m, mm, rpm, kg)."""
    f, chute, feeder = config.furnace, config.furnace.chute, config.furnace.feeder
    return {
        "name": config.name,
        "source": source,
        "state_key": state_key,
        "gravity_m_s2": f.gravity,
        "geometry": {"throat_diameter_m": 2 * f.throat_radius, "throat_height_m": f.throat_height,
                     "stack_angle_deg": math.degrees(f.stack_angle), "stack_height_m": f.stack_height,
                     "stock_rod_radius_m": f.stock_rod_radius},
        "chute": {"length_m": chute.length, "offset_m": chute.offset, "tip_clearance_m": chute.tip_clearance,
                  "valve_height_m": chute.valve_height, "speed_rpm": chute.rotation_speed * 60 / (2 * math.pi),
                  "contact_angle_deg": math.degrees(chute.contact_angle)},
        "feeder": {"throttle_opening_deg": math.degrees(feeder.throttle_opening),
                   "pipe_diameter_mm": feeder.pipe_diameter * 1000.0},
        "charging": {"reference_stock_line_m": config.reference_stock_line, "sequence": list(config.matrix.sequence),
                     "batch_mass_kg": dict(config.batch_mass),
                     **{m: gear_rows(gears) for m, gears in config.matrix.gears.items()}},
        "layers": {"memory_depth_m": config.memory_depth},
        "materials": {name: material_table(m) for name, m in config.materials.items()},
        "stock_line_range_m": [chute.suspension_depth, f.bottom_depth],
    }


@router.get("/v1/furnace", response_model=FurnaceAnswer)
async def furnace(request: Request):
    """The furnace in use: geometry, chute, feeder, materials, charging matrix, with units in the key names."""
    return request.app.state.furnace_document

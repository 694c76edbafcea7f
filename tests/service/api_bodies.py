"""Request bodies and answer checks shared by the REST service tests."""

from __future__ import annotations

import json

from burden.service.schemas import MATRIX_EXAMPLE

BATCH_KG = {"ore": 36000.0, "coke": 8800.0}


def dump_body(dump_id: str, material: str = "coke", stock_line_m: float = 1.6, **extra) -> dict:
    """A valid dump with the furnace file's gears and batch mass for ``material``."""
    return {"dump_id": dump_id, "material": material, "stock_line_m": stock_line_m,
            "batch_mass_kg": BATCH_KG[material], "matrix": MATRIX_EXAMPLE[material], **extra}


def charge_bodies(prefix: str, charges: int, stock_lines=(1.6, 2.2, 1.9)) -> list[dict]:
    """``charges`` coke-then-ore pairs of dumps at varying stock lines."""
    bodies = []
    for i in range(charges):
        line = stock_lines[i % len(stock_lines)]
        bodies += [dump_body(f"{prefix}-{i}-coke", "coke", line), dump_body(f"{prefix}-{i}-ore", "ore", line)]
    return bodies


TRAJECTORY = {"material": "sinter", "stock_line_m": 2.0, "angles_deg": [20, 25, 30, 35, 40, 45]}
CORRECTION = {"stock_line_m": 3.0, "matrix": MATRIX_EXAMPLE}


def strict_json(text: str):
    """``text`` parsed as JSON proper: a NaN or an infinity in it fails the test."""
    def refuse(constant):
        raise AssertionError(f"the answer holds {constant}")

    return json.loads(text, parse_constant=refuse)

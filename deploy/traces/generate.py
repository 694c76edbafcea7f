"""Writes the stock-line traces in this folder; run ``python deploy/traces/generate.py`` to remake them.

Each trace is a plant's charging log as the level-2 system would replay it: coke then ore, a dump
every four to six minutes, the stock line read by the stock rods (a few cm of noise) and the
batch weighed in the hopper. The random generator is seeded, so the files are reproducible and a
test checks that they match what this script writes. Only the standard library is used.
"""

from __future__ import annotations

import csv
import io
import math
import random
from datetime import UTC, datetime, timedelta
from pathlib import Path

HERE = Path(__file__).resolve().parent
SPECIFIED_LINE = 1.4
BATCH_KG = {"coke": 8800.0, "ore": 36000.0}
HOPPER_NOISE_KG = {"coke": 40.0, "ore": 150.0}
NEW_MATRIX = {"ore": "43,41,39,36,32/3,3,3,3,2", "coke": "42,40,38,35,31,26/3,3,3,3,2,2"}
NOISY_START = datetime(2024, 3, 4, 6, 0, tzinfo=UTC)


def dump_times(rng: random.Random, hours: float) -> list[float]:
    """Dump times [s]: one every 4-6 minutes."""
    times, t = [], 0.0
    while t < hours * 3600.0:
        times.append(round(t))
        t += rng.uniform(240.0, 360.0)
    return times


def normal(t, rng):
    return SPECIFIED_LINE


def slip(t, rng):
    """Normal for 50 min, a sudden slip to 2.9 m that the charging recovers from over 75 min,
    then back to the specified line within 30 min."""
    minutes = t / 60.0
    if minutes < 50:
        return SPECIFIED_LINE
    if minutes < 125:
        return 2.9 - 0.4 * (minutes - 50) / 75
    if minutes < 155:
        return 2.5 - (2.5 - SPECIFIED_LINE) * (minutes - 125) / 30
    return SPECIFIED_LINE


def drift(t, rng):
    """A slow drift from the specified line down to 2.3 m over four hours."""
    return SPECIFIED_LINE + 0.9 * t / (4 * 3600.0)


def noisy(t, rng):
    """A stock rod that scatters by 8 cm and now and then hangs on the burden for a reading."""
    hang = rng.uniform(-0.45, -0.25) if rng.random() < 0.08 else 0.0
    return SPECIFIED_LINE + rng.gauss(0.0, 0.06) + hang


SCENARIOS = {
    # name: (stock line, hours, rod noise [m], reading resolution [m], ISO times)
    "normal": (normal, 3.0, 0.02, 0.01, False),
    "slip": (slip, 4.0, 0.02, 0.001, False),
    "drift": (drift, 4.0, 0.015, 0.001, False),
    "noisy": (noisy, 3.0, 0.0, 0.001, True),
    "matrix_change": (normal, 4.0, 0.03, 0.01, False),
}


def scenario_rows(name: str, seed: int) -> list[dict]:
    line, hours, noise, resolution, iso = SCENARIOS[name]
    rng = random.Random(seed)
    rows = []
    for i, t in enumerate(dump_times(rng, hours)):
        material = ("coke", "ore")[i % 2]
        depth = line(t, rng) + rng.gauss(0.0, noise)
        rows.append({
            "time_s": t,
            "dump_id": f"{name.replace('_', '-')}-{i + 1:04d}",
            "material": material,
            "stock_line_m": f"{round(depth / resolution) * resolution:.{_decimals(resolution)}f}",
            "batch_mass_kg": f"{round(BATCH_KG[material] + rng.gauss(0.0, HOPPER_NOISE_KG[material]), -1):.0f}",
            "matrix": NEW_MATRIX[material] if name == "matrix_change" and t >= hours * 1800.0 else "",
            "expect": "ok",
        })
    return iso_times(rows) if iso else rows


def _decimals(resolution: float) -> int:
    return max(0, -math.floor(math.log10(resolution) + 1e-9))


def bad_rows() -> list[dict]:
    """Good dumps interleaved with every kind of bad row a recorded trace can hold."""
    def row(t, n, material, line, mass, expect, matrix=""):
        return {"time_s": t, "dump_id": f"bad-{n:04d}" if isinstance(n, int) else n, "material": material,
                "stock_line_m": line, "batch_mass_kg": mass, "matrix": matrix, "expect": expect}
    return [
        row(0, 1, "coke", "1.41", "8790", "ok"),
        row(290, 2, "ore", "1.39", "36020", "ok"),
        row(590, 3, "coke", "", "8810", "client"),                  # stock rod reading missing
        row(600, 4, "coke", "1.42", "", "client"),                  # hopper weight missing
        row(610, "", "coke", "1.42", "8800", "client"),             # no dump id
        row(620, 5, "coke", "1.4x", "8800", "client"),              # not a number
        row(630, 6, "coke", "-1.5", "8800", "422"),                 # above the operating range (and the tip)
        row(640, 7, "coke", "nan", "8800", "422"),                  # the rod's NaN, sent as JSON NaN
        row(650, 8, "coke", "1.40", "-8800", "422"),                # negative batch mass
        row(660, 9, "coke", "1.40", "0", "422"),                    # zero batch mass
        row(670, 10, "slag", "1.40", "5000", "422", "30,25/2,2"),   # unknown material
        row(680, 11, "coke", "1.40", "8800", "client", "41,39,37/3,3"),  # malformed matrix
        row(690, 12, "coke", "1.40", "8800", "422", "95,39/3,3"),   # angle out of range
        row(700, 13, "coke", "1.40", "8800", "422", "41,39/0,3"),   # zero rings
        row(710, 14, "coke", "inf", "8800", "422"),                 # Infinity
        row(880, 2, "ore", "1.39", "36020", "ok"),                  # a retry: same id, same body
        row(890, 2, "ore", "1.52", "36020", "409"),                 # same id, another body
        row(900, 15, "coke", "1.43", "8800", "ok"),
        row(1190, 16, "ore", "1.38", "35980", "ok"),
    ]


def csv_text(rows: list[dict]) -> str:
    out = io.StringIO()
    writer = csv.DictWriter(out, list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()


def iso_times(rows: list[dict]) -> list[dict]:
    """The same rows with an ISO 8601 ``time`` column in place of ``time_s``."""
    return [{"time": (NOISY_START + timedelta(seconds=r["time_s"])).isoformat().replace("+00:00", "Z"),
             **{k: v for k, v in r.items() if k != "time_s"}} for r in rows]


def traces() -> dict[str, str]:
    """File name -> CSV text of every trace."""
    files = {f"{name}.csv": csv_text(scenario_rows(name, seed)) for seed, name in enumerate(SCENARIOS)}
    files["bad_rows.csv"] = csv_text(bad_rows())
    return files


def main():
    for name, text in traces().items():
        (HERE / name).write_text(text)


if __name__ == "__main__":
    main()

"""Accuracy against time, knob by knob (``burden bench accuracy``).

Every study measures, side by side in one run, the error of each setting against a converged
reference of the same model (or against the paper's DEM figures) and the median time per call.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from burden.model import default_furnace
from burden.model.correction import RootSearch, correct_angles
from burden.model.effects import Effects
from burden.model.landing import FlatStockLine
from burden.model.scene import PRESETS
from burden.model.trajectory import Stream, solve_trajectories

from .harness import Timing, time_calls

TABLE_7_ANGLES = np.radians([20, 25, 30, 35, 40, 45])
TABLE_7_DEM = np.array([0.82, 1.22, 1.61, 2.03, 2.42, 2.74])
TABLES_3_5_DEM = {
    "pellet": [11.47, 11.07, 10.82, 10.63, 10.50, 10.40],
    "sinter": [11.39, 11.03, 10.79, 10.60, 10.47, 10.36],
    "coke": [11.48, 11.10, 10.84, 10.65, 10.50, 10.40],
}


@dataclass(frozen=True)
class Point:
    """One setting of one knob: its error (named, with its unit) and its time per call."""

    knob: str
    setting: str
    error_name: str
    error: float
    unit: str
    timing: Timing
    reference: bool = False
    series: str = ""
    """Settings of one knob that form one curve (one solver, one stock line); the knob's name when empty."""


def _rounds(quick: bool) -> int:
    return 5 if quick else 15


def matrix_streams(config=None, effects: Effects = Effects()):
    """The furnace file's whole matrix as one stream per gear, with the nominal angles."""
    config = config or default_furnace()
    rows = config.matrix.rows()
    stream = Stream.of([config.material(m) for m, _ in rows], config.furnace, effects)
    return config, stream, np.array([g.chute_angle for _, g in rows])


def root_search(quick: bool) -> list[Point]:
    """Tolerance and iteration cap (the paper's ND) of the correction's root search."""
    config, stream, nominal = matrix_streams()
    furnace = config.furnace
    reference = RootSearch("illinois", tolerance=1e-13, max_iterations=200)
    settings = {"illinois, converged (reference)": reference}
    for tol_deg in ((1e-2, 1e-4, 1e-6) if quick else (1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 1e-8)):
        settings[f"illinois, tol {tol_deg:g} deg"] = RootSearch("illinois", math.radians(tol_deg))
    for nd in ((2, 6, 10, 14) if quick else (1, 2, 4, 6, 8, 10, 14, 20, 30)):
        settings[f"bisection, ND = {nd}"] = RootSearch("bisection", 1e-13, nd)

    def run(search):
        return [correct_angles(furnace, stream, nominal, h, config.reference_stock_line, search=search).corrected_angle
                for h in (3.0, 4.0)]

    exact = run(reference)
    timings = time_calls({name: (lambda s=s: run(s)) for name, s in settings.items()}, rounds=_rounds(quick))
    points = []
    for name, search in settings.items():
        error = max(np.max(np.abs(a - b)) for a, b in zip(run(search), exact))
        points.append(Point("root search", name, "max |angle - converged| over 11 gears at 3 and 4 m",
                            math.degrees(error), "deg", _per_call(timings[name], 2), search is reference,
                            search.method))
    return points


def chute_motion(quick: bool) -> list[Point]:
    """The closed-form Eq. 2 against the integrated chute motion with Coriolis side-wall friction."""
    config = default_furnace()
    furnace = config.furnace
    coriolis = Effects(coriolis=True)
    stream = Stream.of(config.material("sinter"), furnace, coriolis)
    landing = FlatStockLine(2.0)

    def solve(effects, rtol=1e-8):
        return solve_trajectories(furnace, stream, TABLE_7_ANGLES, landing, effects, rtol).falling_point

    exact = solve(coriolis, 1e-12)
    settings: dict[str, Callable[[], np.ndarray]] = {"closed form, no Coriolis (Eq. 2)": lambda: solve(Effects())}
    for rtol in ((1e-3, 1e-6, 1e-9) if quick else (1e-3, 1e-4, 1e-6, 1e-8, 1e-10)):
        settings[f"Coriolis ODE, rtol {rtol:g}"] = lambda r=rtol: solve(coriolis, r)
    settings["Coriolis ODE, rtol 1e-12 (reference)"] = lambda: solve(coriolis, 1e-12)
    timings = time_calls(settings, rounds=_rounds(quick))
    return [Point("chute motion", name, "max |L - Coriolis ODE at rtol 1e-12| (sinter, Table 7 angles, 2 m)",
                  float(np.max(np.abs(fn() - exact))), "m", timings[name], "reference" in name,
                  name.split(",")[0])
            for name, fn in settings.items()]


def trajectory_models(quick: bool) -> list[Point]:
    """The paper's original and improved models against its DEM (Table 7, Tables 3-5)."""
    config = default_furnace()
    furnace = config.furnace

    def solve(material, effects):
        stream = Stream.of(config.material(material), furnace, effects)
        return solve_trajectories(furnace, stream, TABLE_7_ANGLES, FlatStockLine(2.0), effects)

    timings = time_calls({p: (lambda e=e: solve("sinter", e)) for p, e in PRESETS.items()}, rounds=_rounds(quick))
    points = []
    for preset, effects in PRESETS.items():
        relative = np.max(np.abs(solve("sinter", effects).free_falling_point / TABLE_7_DEM - 1.0)) * 100.0
        points.append(Point("trajectory model", preset, "max |L/L_DEM - 1|, Table 7", float(relative), "%",
                            timings[preset], series="Table 7"))
        speeds = max(np.max(np.abs(solve(m, effects).impact_speed / np.array(dem) - 1.0))
                     for m, dem in TABLES_3_5_DEM.items())
        points.append(Point("trajectory model", preset, "max |v_b/v_b,DEM - 1|, Tables 3-5", float(speeds) * 100.0,
                            "%", timings[preset], series="Tables 3-5"))
    return points


ONLINE_STOCK_LINE = 3.0
"""The stock line [m] of the profile studies: a low stock line, where the correction matters."""
COMMON_RADII = np.linspace(0.0, 1.0, 201)
"""Fractional radii [-] on which profiles of different grids are compared."""


def _chain(cells: int = 120, tolerance: float = 1e-6, landing: str = "stock_line"):
    from burden.model import BurdenChain, Scene

    return BurdenChain(default_furnace(), Scene.build(effects={"landing": landing},
                                                      outputs=("ratio_profile", "profile"),
                                                      numerics={"grid_cells": cells, "volume_tolerance": tolerance}))


def _warm_bed(chain, stock_line: float):
    """The bed after the warm-up charges: the state an online charge lands on."""
    return chain.run(stock_line).bed


def _ore_fraction(result) -> np.ndarray:
    ratio = result.ratio_profile
    return np.interp(COMMON_RADII, ratio.fractional_radius, ratio.ore_fraction)


def _rms(a, b) -> float:
    return float(np.sqrt(np.mean(np.square(a - b))))


def _charge_study(knob: str, settings: dict, reference: str, quick: bool) -> list[Point]:
    """Time one charge with the ratio on each setting's own warmed bed; compare the ore fraction."""
    beds = {name: _warm_bed(chain, ONLINE_STOCK_LINE) for name, chain in settings.items()}

    def charge(name):
        return settings[name].run(ONLINE_STOCK_LINE, bed=beds[name])

    exact = _ore_fraction(charge(reference))
    timings = time_calls({name: (lambda n=name: charge(n)) for name in settings}, rounds=_rounds(quick))
    return [Point(knob, name, f"RMS ore fraction vs {reference}, {ONLINE_STOCK_LINE:g} m stock line",
                  _rms(_ore_fraction(charge(name)), exact), "-", timings[name], name == reference)
            for name in settings]


def grid_cells(quick: bool) -> list[Point]:
    """Radial cells of the profile model (one charge with the ratio, at the online tolerance)."""
    cells = (30, 60, 120, 240, 1920) if quick else (15, 30, 60, 120, 240, 480, 960, 1920)
    settings = {f"{n} cells": _chain(cells=n) for n in cells}
    return _charge_study("grid cells", settings, f"{cells[-1]} cells", quick)


def volume_tolerance(quick: bool) -> list[Point]:
    """``eps`` of Eq. 4, relative to the ring volume."""
    tolerances = (1e-1, 1e-3, 1e-6, 1e-12) if quick else (1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 1e-9, 1e-12)
    settings = {f"eps {t:g}": _chain(tolerance=t) for t in tolerances}
    return _charge_study("volume tolerance", settings, f"eps {tolerances[-1]:g}", quick)


def landing(quick: bool) -> list[Point]:
    """The paper's flat stock line against the level the burden has, and against the surface, on the same bed.

    The paper puts the flat stock line's error at about 6 % (Sect. 2.1.1): the level rises while a
    dump is laid, and descends before it, so each ring meets a flat line that is no longer at the
    measured depth. ``level`` measures that: each ring's falling point on the flat measured stock
    line against its falling point on a flat line at the level the burden has (read at the stock
    rod) when the ring lands. ``surface`` is a different quantity: the flat falling points
    against those on the heap-shaped surface the rings before each ring left.
    """
    points = []
    for stock_line in ((3.0,) if quick else (2.0, 3.0, 4.0)):
        flat, surface = _chain(), _chain(landing="surface")
        bed = _warm_bed(flat, stock_line)
        runs = {name: (lambda c=c, h=stock_line, b=bed: c.run(h, bed=b))
                for name, c in (("stock_line", flat), ("surface", surface))}
        timings = time_calls(runs, rounds=_rounds(quick))
        results = {name: run() for name, run in runs.items()}
        rings = {name: _ring_falling_points(res) for name, res in results.items()}
        moved = np.abs(rings["stock_line"] / rings["surface"] - 1.0) * 100.0
        fraction = _rms(_ore_fraction(results["stock_line"]), _ore_fraction(results["surface"]))
        series = f"flat stock line at {stock_line:g} m"
        rose = _level_error(flat, bed, stock_line)
        points.append(Point("landing", f"stock_line, {stock_line:g} m", "mean |L_h/L_level - 1| over the rings "
                            "(the paper's 6 %)", rose, "%", timings["stock_line"], series=series + " vs level"))
        for name in runs:
            reference = name == "surface"
            points.append(Point("landing", f"{name}, {stock_line:g} m", "mean |L_flat/L_surface - 1| over the rings",
                                0.0 if reference else float(np.mean(moved)), "%", timings[name], reference, series))
            points.append(Point("landing", f"{name}, {stock_line:g} m", "RMS ore fraction vs surface landing",
                                0.0 if reference else fraction, "-", timings[name], reference, series))
    return points


def _ring_falling_points(result) -> np.ndarray:
    """The falling point [m] of every ring of a charge, in charging order."""
    return np.repeat([r.falling_point for b in result.profile.batches for r in b.rings],
                     [r.rings for b in result.profile.batches for r in b.rings])


def _level_error(chain, bed, stock_line: float) -> float:
    """Mean ``|L_h/L_level - 1|`` [%] over the rings of one charge on ``bed``: each ring's free
    falling point (Eq. 3) on the flat stock line ``h`` [m] against the one on a flat line at the
    level [m] the burden has at the stock rod when the ring lands (after the descent, raised by
    the rings before it)."""
    from burden.model.charging import BatchPlan, charge, charge_batches
    from burden.model.descent import boundary_points
    from burden.model.trajectory import free_falling_point

    config, effects = chain.config, chain.scene.effects
    furnace = config.furnace
    gears = chain.run(stock_line, bed=bed).angles
    plans, landed = [], []
    for material, mass in charge_batches(config.matrix, config.batch_mass):
        own = [a for a in gears if a.material == material]
        falling = np.repeat([a.falling_point for a in own], [a.rings for a in own])
        angles = np.repeat([a.corrected_angle for a in own], [a.rings for a in own])

        def aim(ring, top, falling=falling, angles=angles, material=material):
            radius, depth = boundary_points(furnace, bed.rho, top)
            landed.append((material, angles[ring], float(np.interp(furnace.stock_rod_radius, radius, depth))))
            return float(falling[ring])

        plans.append(BatchPlan(config.material(material), config.matrix.gears[material],
                               np.array([a.corrected_angle for a in own]), mass, aim))
    charge(furnace, bed, plans, stock_line, config.memory_depth, chain.scene.numerics.volume_tolerance)
    errors = []
    for material in dict.fromkeys(m for m, _, _ in landed):
        angles, levels = (np.array(column) for column in list(zip(*[(a, z) for m, a, z in landed if m == material])))
        stream = Stream.of(config.material(material), furnace, effects)
        at_h, at_level = (free_falling_point(furnace, stream, angles, depth, effects) for depth in (stock_line, levels))
        errors.extend(np.abs(at_h / at_level - 1.0) * 100.0)
    return float(np.mean(errors))


CORRECTION_STOCK_LINES = (3.0, 4.0)
"""The measured stock lines [m] of the correction study: the paper's low stock lines (Sect. 3.4)."""


def correction_target(quick: bool) -> list[Point]:
    """What each correction keeps of the ore/coke profile, and what it costs.

    The error is the RMS distance of the ore fraction of a what-if charge at the measured stock
    line from that at the reference stock line, against the fractional radius; the time is one
    correction (the ``angles`` output alone). The nominal angles are charged without a correction.
    """
    from burden.model import BurdenChain, Scene
    from burden.model.correction import CORRECTIONS
    from burden.model.matching import ore_fraction_profile
    from burden.model.profile import grid_nodes
    from burden.model.scene import RunState

    config = default_furnace()

    def chain(name, outputs):
        return BurdenChain(config, Scene.build(outputs=outputs, correction=name))

    reference = _ore_fraction(chain("eq12", ("ratio_profile",)).run(config.reference_stock_line))
    points = []
    for stock_line in CORRECTION_STOCK_LINES:
        plain = chain("eq12", ("angles",))
        steady, matrix = plain.steady_charge(RunState(stock_line, config.reference_stock_line, config.matrix, None,
                                                      None))
        fraction = ore_fraction_profile(steady, [g.chute_angle for _, g in matrix.rows()], stock_line)
        profiles = {"nominal angles": np.interp(COMMON_RADII, grid_nodes(steady.cells), fraction)}
        runs: dict[str, Callable[[], object]] = {"nominal angles": lambda: None}
        for name in CORRECTIONS:
            profiles[name] = _ore_fraction(chain(name, ("ratio_profile",)).run(stock_line))
            corrected = chain(name, ("angles",))
            runs[name] = lambda c=corrected, h=stock_line: c.run(h)
        timings = time_calls(runs, rounds=3 if quick else 7, warmup=1)
        for name, profile in profiles.items():
            points.append(Point("correction", f"{name}, {stock_line:g} m",
                                f"RMS ore fraction vs the {config.reference_stock_line:g} m profile",
                                _rms(profile, reference), "-", timings[name], series=f"{stock_line:g} m stock line"))
    return points


def _per_call(timing: Timing, calls: int) -> Timing:
    return Timing(*(v / calls for v in (timing.median, timing.q1, timing.q3, timing.minimum)), timing.runs)


STUDIES: dict[str, Callable[[bool], list[Point]]] = {
    "grid cells": grid_cells,
    "volume tolerance": volume_tolerance,
    "root search": root_search,
    "chute motion": chute_motion,
    "trajectory model": trajectory_models,
    "landing": landing,
    "correction": correction_target,
}
"""Knob studies by name; each returns its points, reference included."""

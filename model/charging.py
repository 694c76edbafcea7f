"""Charging: matrices, batches and their plans, laying a batch, warm-up charges (paper Sect. 3.4).

A matrix such as ``O(42,40,38,35,31 / 3,3,3,3,2)`` lists, for one material, the chute angle of
each gear (superscripts) and how many chute revolutions, hence rings, are charged at it
(subscripts). The gears are charged in the order listed. A batch is laid ring by ring, each
ring a heap of the profile model (:mod:`burden.model.profile`) at its falling point on the current
surface. A :class:`BatchPlan` says, before anything is laid, at which corrected angle each gear
charges and where its rings aim (:data:`AIMS`, one way per landing of
:data:`burden.model.effects.LANDINGS`); :func:`charge` lays plans one after the other and
:func:`warm_up` lays them on a fresh bed until its surface is shaped by the same matrix.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .descent import BurdenBed, Descent, boundary_points, descend_for_charge, descend_to_stock_line, flat_bed, trim
from .effects import Effects
from .errors import InvalidInput, PhysicallyImpossible, choose, is_integer, shown
from .furnace import Furnace, chute_geometry
from .landing import BurdenSurface
from .materials import Material
from .profile import grid_nodes, lay_heap, lay_heaps, volume_between
from .trajectory import Stream, chute_slide, trajectories_after


@dataclass(frozen=True)
class Gear:
    """One gear of a charging matrix.

    Parameters
    ----------
    number : int
        The gear's label (9 is the outermost in the paper's matrices).
    chute_angle : float [rad]
    rings : int
        Chute revolutions at this gear.
    """

    number: int
    chute_angle: float
    rings: int


@dataclass(frozen=True)
class ChargingMatrix:
    """Gears per material, in charging order, and the order the materials are charged in."""

    gears: Mapping[str, tuple[Gear, ...]]
    sequence: tuple[str, ...] = ("coke", "ore")

    def __post_init__(self):
        if not self.gears:
            raise InvalidInput("matrix", "must name at least one material")
        for material, gears in self.gears.items():
            check_gears(gears, f"matrix.{material}")
        missing = [m for m in self.sequence if m not in self.gears]
        unlisted = [m for m in self.gears if m not in self.sequence]
        if missing or unlisted or len(set(self.sequence)) != len(self.sequence):
            raise InvalidInput("matrix.sequence", f"must list each material of the matrix once; "
                                                  f"not in the matrix: {', '.join(missing) or 'none'}; "
                                                  f"not in the sequence: {', '.join(unlisted) or 'none'}")

    def with_gears(self, gears: Mapping[str, Sequence[Gear]]) -> ChargingMatrix:
        """This matrix with the gears of each material in ``gears`` replaced; a new material is
        charged last."""
        replaced = {**self.gears, **{m: tuple(g) for m, g in gears.items()}}
        return ChargingMatrix(replaced, self.sequence + tuple(m for m in gears if m not in self.sequence))

    def rows(self):
        """``(material, gear)`` pairs in charging order."""
        return [(m, g) for m in self.sequence for g in self.gears[m]]


def repeated_gears(numbers: Sequence[int]) -> str | None:
    """``"repeats gear number 9: give each gear once"`` where gear numbers are given more than once
    (each named once, in the order first given), else None."""
    repeated = [number for number, count in Counter(numbers).items() if count > 1]
    return f"repeats gear number {', '.join(map(shown, repeated))}: give each gear once" if repeated else None


def check_gears(gears, field: str):
    """Refuse an empty gear list, repeated gear numbers, bad ring counts or angles."""
    if not gears:
        raise InvalidInput(field, "must hold at least one gear")
    repeats = repeated_gears([g.number for g in gears])
    if repeats:
        raise InvalidInput(field, repeats)
    for i, g in enumerate(gears):
        if not (is_integer(g.rings) and 1 <= g.rings <= 100):
            raise InvalidInput(f"{field}[{i}].rings", f"must be an integer in [1, 100], got {shown(g.rings)}")
        if not (np.isfinite(g.chute_angle) and 0 <= g.chute_angle <= np.pi / 2):
            raise InvalidInput(f"{field}[{i}].angle", f"must lie in [0, 90] deg, got {np.degrees(g.chute_angle):g}")


def ring_angles(gears, angles=None):
    """Chute angle [rad] of every ring of a batch, in charging order.

    ``angles`` overrides the gears' nominal angles, one per gear (the corrected angles).
    """
    return gear_angles(gears, angles).repeat([g.rings for g in gears])


def gear_angles(gears, angles=None):
    """Chute angle [rad] of each gear: ``angles`` (the corrected ones) or else the nominal ones."""
    return np.array([g.chute_angle for g in gears]) if angles is None else np.asarray(angles, float)


def ring_volume(mass: float, bulk_density: float, rings: int) -> float:
    """Volume of one ring [m^3]: batch mass / bulk density / rings of the batch (docs/profile.md,
    "Heaps": one ring per chute revolution).

    Parameters
    ----------
    mass : float [kg]
    bulk_density : float [kg/m^3]
    rings : int
    """
    check_mass(mass, "batch_mass")
    return float(mass) / bulk_density / rings


def amount(value: float) -> str:
    """A number as a message says it: ``144,000``, ``68.5``, and ``1e+300`` where digits would fill lines
    (or ``2e-05`` where a fixed point would show none).

    >>> amount(144000.0), amount(68.5), amount(1e300), amount(2e-5)
    ('144,000', '68.5', '1e+300', '2e-05')
    """
    if 1e-3 <= abs(value) < 1e15:
        return f"{value:,.3f}".rstrip("0").rstrip(".")
    return f"{value:.4g}"


def kilograms(mass: float) -> str:
    """A mass [kg] as a message says it (:func:`amount`): ``144,000 kg``."""
    return f"{amount(mass)} kg"


def check_mass(mass, field: str):
    """Refuse a batch mass [kg] that is not positive and finite."""
    if not (np.isfinite(mass) and mass > 0):
        raise InvalidInput(field, f"must be a positive finite mass, got {shown(mass)}")


@dataclass(frozen=True)
class Ring:
    """One heap as laid: where it fell, and the chute revolutions it stands for.

    Consecutive revolutions at one gear with a falling point fixed in advance (the flat stock
    line's) lay nested heaps: same apex radius, same slopes, each apex higher than the last, so
    ``max(f, h_1, ..., h_n) = max(f, h_n)``. They are laid as one heap of ``n`` ring volumes,
    which is exact.

    Attributes
    ----------
    gear : int
    chute_angle : float [rad]
    falling_point : float [m]
        The heap's apex radius.
    apex_depth : float [m]
        After the last of its revolutions.
    volume : float [m^3]
        ``rings * V_r``.
    residual : float [-]
        ``|V_laid - volume| / volume`` reached by the apex search.
    iterations : int
    rings : int
        Chute revolutions laid by this heap.
    """

    gear: int
    chute_angle: float
    falling_point: float
    apex_depth: float
    volume: float
    residual: float
    iterations: int
    rings: int = 1


@dataclass(frozen=True)
class BatchRecord:
    """One batch as charged.

    Attributes
    ----------
    material, kind : str
    mass : float [kg]
    volume : float [m^3]
        Batch mass / bulk density.
    laid_volume : float [m^3]
        Sum of the heaps' volumes on the grid.
    rings : tuple of Ring
    descent : burden.model.descent.Descent
        How the bed descended before the batch.
    """

    material: str
    kind: str
    mass: float
    volume: float
    laid_volume: float
    rings: tuple[Ring, ...]
    descent: Descent

    @property
    def max_residual(self) -> float:
        return max(r.residual for r in self.rings)


def lay_batch(furnace: Furnace, bed: BurdenBed, material: Material, gears, angles, mass: float, aim,
              stock_line: float, memory_depth: float, tolerance: float = 1e-6) -> tuple[BurdenBed, BatchRecord]:
    """Charge one batch: descend to the stock line, lay its rings one by one, keep it as a layer.

    Parameters
    ----------
    furnace : Furnace
    bed : BurdenBed
    material : Material
    gears : sequence of Gear
        The batch's gears in charging order.
    angles : ndarray [rad]
        The chute angle of each gear (the corrected angles).
    mass : float [kg]
    aim : ndarray [m] or callable ``(ring_index, surface_volume_coordinate) -> float``
        Each ring's falling point, fixed in advance (then the revolutions of a gear are laid as
        one nested heap, see :class:`Ring`, and the batch's heaps together by
        :func:`burden.model.profile.lay_heaps`), or found from the surface it lands on (``W``
        [m^3] on the grid).
    stock_line : float [m]
        Read at the stock rod; the bed descends to it first.
    memory_depth : float [m]
        Layers wholly below it are summarised (:func:`burden.model.descent.trim`).
    tolerance : float [-]
        Relative volume tolerance of each heap (Eq. 4).
    """
    bed, descent, depth = descend_for_charge(bed, furnace, stock_line)
    per_ring = ring_volume(mass, material.bulk_density, sum(g.rings for g in gears))
    chute_angles = ring_angles(gears, angles)
    numbers = [g.number for g in gears for _ in range(g.rings)]
    outer = material.repose.outer(chute_angles).tolist()
    top = bed.top
    heaps = _heaps(numbers, chute_angles, aim)
    volumes, outers = [count * per_ring for _, count in heaps], [outer[first] for first, _ in heaps]
    if callable(aim):
        falling_points, laid_heaps = [], []
        for (first, _), volume, outer_angle in zip(heaps, volumes, outers):
            falling_points.append(_falling_point(aim(first, top), first, numbers, material))
            laid_heaps.append(lay_heap(furnace, top, depth, volume, falling_points[-1], material.repose.inner,
                                       outer_angle, tolerance))
            top, depth = laid_heaps[-1].volume_coordinate, laid_heaps[-1].depth
    else:
        falling_points = [_falling_point(aim[first], first, numbers, material) for first, _ in heaps]
        laid_heaps = lay_heaps(furnace, top, depth, volumes, falling_points, material.repose.inner, outers, tolerance)
        top = laid_heaps[-1].volume_coordinate
    rings = [Ring(numbers[first], float(chute_angles[first]), falling_point, heap.apex_depth, volume, heap.residual,
                  heap.iterations, count)
             for (first, count), volume, falling_point, heap in zip(heaps, volumes, falling_points, laid_heaps)]
    _check_heaps_in_throat(furnace, material, rings, mass, stock_line)
    laid = float(volume_between(bed.top, top, bed.cells))
    record = BatchRecord(material.name, material.kind, float(mass), float(mass) / material.bulk_density,
                         laid, tuple(rings), descent)
    return trim(bed.with_layer(top, material.name, material.kind), furnace, memory_depth), record


def _check_heaps_in_throat(furnace: Furnace, material: Material, rings: Sequence[Ring], mass: float,
                           stock_line: float):
    """Refuse a batch whose heaps rise to the chute's suspension point, the top of the furnace as the
    model knows it (where a stock line must also lie below): the whole chute would stand in the
    burden (docs/profile.md, "Charge, batches, dumps")."""
    highest = min(rings, key=lambda ring: ring.apex_depth)
    top = furnace.chute.suspension_depth
    if highest.apex_depth <= top:
        raise PhysicallyImpossible(
            f"matrix.{material.name}.gear_{highest.gear}",
            f"the heap of this gear would reach z = {highest.apex_depth:,.5g} m, above the chute's suspension point "
            f"(z = {top:.5g} m): {kilograms(mass)} of {material.name} does not fit in the furnace at a "
            f"{stock_line:g} m stock line; a deeper stock line or a smaller batch does")


def stream_start(furnace: Furnace, chute_angle: float) -> tuple[float, str]:
    """Depth [m] where the stream of a chute angle [rad] sets off downward, and what is there: the
    chute tip (Eq. 3), or the throttle valve where the stream misses the chute."""
    length, _, tip_depth = chute_geometry(furnace.chute, math.sin(chute_angle), math.cos(chute_angle))
    if length > 0:  # the same rule as the trajectories' launch point
        return tip_depth, "the chute tip"
    return furnace.chute.valve_depth, "the throttle valve"


def heaps_above_their_stream(furnace: Furnace, batch: BatchRecord) -> list[tuple[Ring, float, str]]:
    """The heaps of ``batch`` whose apex lies above where their stream starts
    (:func:`stream_start`), with that depth [m] and its name: no stream lands there, so the
    flat stock line's falling point overstates how high the heap piles."""
    above = []
    for ring in batch.rings:
        start, where = stream_start(furnace, ring.chute_angle)
        if ring.apex_depth < start:
            above.append((ring, start, where))
    return above


def _falling_point(value, ring: int, numbers, material: Material) -> float:
    """A ring's falling point [m], refused where it reaches no burden."""
    falling_point = float(value)
    if not math.isfinite(falling_point):
        raise PhysicallyImpossible(f"matrix.{material.name}.gear_{numbers[ring]}",
                                   f"ring {ring + 1} of the batch reaches no burden surface")
    return falling_point


def _heaps(numbers, chute_angles, aim):
    """``(first ring, rings)`` of each heap: runs of rings at one gear, angle and fixed falling
    point; every ring on its own when the falling point depends on the surface."""
    if callable(aim):
        return [(i, 1) for i in range(len(numbers))]
    keys = list(zip(numbers, np.asarray(chute_angles).tolist(), np.asarray(aim, float).tolist()))
    starts = [i for i in range(len(keys)) if i == 0 or keys[i] != keys[i - 1]]
    return [(s, e - s) for s, e in zip(starts, starts[1:] + [len(keys)])]


@dataclass(frozen=True)
class ChargeProfile:
    """The burden profile of a charge (the ``profile`` output).

    Attributes
    ----------
    stock_line : float [m]
    surface_before : burden.model.landing.BurdenSurface
        The burden surface before the charge, before any descent.
    surface : burden.model.landing.BurdenSurface
        The burden surface after the charge.
    batches : tuple of BatchRecord
        In charging order, each with its rings.
    warmup_charges : int
        Charges laid on a fresh bed before this one (0 when a burden state was given).
    volume_tolerance : float [-]
    """

    stock_line: float
    surface_before: BurdenSurface
    surface: BurdenSurface
    batches: tuple[BatchRecord, ...]
    warmup_charges: int
    volume_tolerance: float

    @property
    def max_residual(self) -> float:
        return max(b.max_residual for b in self.batches)


def charge_batches(matrix: ChargingMatrix, batch_mass: Mapping[str, float],
                   batches: Sequence[tuple[str, float]] | None = None) -> list[tuple[str, float]]:
    """The ``(material, mass [kg])`` batches of a charge: as given, or ``batch_mass`` in the
    matrix's sequence. Refuses a material the matrix does not charge and a mass that is not
    positive and finite."""
    if batches is None:
        missing = [m for m in matrix.sequence if m not in batch_mass]
        if missing:
            raise InvalidInput("batches", f"the furnace file gives no batch mass for {', '.join(missing)}")
        return [(m, batch_mass[m]) for m in matrix.sequence]
    if not batches:
        raise InvalidInput("batches", "must hold at least one batch")
    for i, (material, mass) in enumerate(batches):
        choose(dict.fromkeys(matrix.sequence), material, f"batches[{i}].material")
        check_mass(mass, f"batches[{i}].mass")
    return list(batches)


Aim = np.ndarray | Callable[[int, np.ndarray], float]
"""Each ring's falling point [m] fixed in advance, or found from the surface it meets (see :func:`lay_batch`)."""


def aim_at_stock_line(furnace: Furnace, material: Material, gears, angles, falling_points,
                      effects: Effects, ode_rtol: float) -> Aim:
    """Every ring lands where its gear's trajectory at the corrected angle met the flat stock line."""
    return np.asarray(falling_points, dtype=float).repeat([g.rings for g in gears])


def aim_at_surface(furnace: Furnace, material: Material, gears, angles, falling_points,
                   effects: Effects, ode_rtol: float) -> Aim:
    """Each ring's trajectory is followed to the surface as the rings before it left it. The slide
    down the chute does not depend on the surface, so it is worked out once for each gear."""
    stream = Stream.of(material, furnace, effects)
    slides = chute_slide(furnace, stream, gear_angles(gears, angles), effects, ode_rtol)
    gear_of_ring = np.repeat(np.arange(len(gears)), [g.rings for g in gears])
    numbers = np.repeat([g.number for g in gears], [g.rings for g in gears])

    def aim(ring: int, surface) -> float:
        landing = BurdenSurface(*boundary_points(furnace, grid_nodes(surface.size - 1), surface))
        slide = slides.entry(gear_of_ring[ring])
        t = trajectories_after(furnace, stream, slide, landing)
        if not t.moving:  # the chute tip's own place: a stream that misses the chute is launched at the valve
            raise PhysicallyImpossible(
                f"matrix.{material.name}.gear_{numbers[ring]}",
                f"ring {ring + 1} of the batch: {t.status[0]}; the burden surface under the chute tip is at "
                f"{float(landing.depth_at(slide.tip_radius)):.2f} m, the tip at {float(slide.tip_depth):.2f} m")
        return float(t.falling_point)

    return aim


AIMS = {"stock_line": aim_at_stock_line, "surface": aim_at_surface}
"""How a charge finds each ring's falling point, by ``effects.landing``."""


@dataclass(frozen=True)
class BatchPlan:
    """One batch ready to be laid.

    Attributes
    ----------
    material : Material
    gears : tuple of Gear
        In charging order.
    angles : ndarray [rad]
        The corrected chute angle of each gear.
    mass : float [kg]
    aim : Aim
        Where the rings land (:data:`AIMS`).
    """

    material: Material
    gears: tuple[Gear, ...]
    angles: np.ndarray
    mass: float
    aim: Aim


def plan_batch(furnace: Furnace, material: Material, gears, angles, falling_points, statuses, mass: float,
               stock_line: float, effects: Effects, ode_rtol: float) -> BatchPlan:
    """The plan of one batch from its gears' corrections: the corrected ``angles`` [rad], the
    ``falling_points`` [m] at the flat stock line and the gear ``statuses``.

    Raises :class:`PhysicallyImpossible` for a gear without a corrected angle (it cannot reach
    the burden at this ``stock_line`` [m]), naming the gear and its status.
    """
    angles = np.asarray(angles, dtype=float)
    for gear, angle, status in zip(gears, angles, statuses):
        if not np.isfinite(angle):
            raise PhysicallyImpossible(f"matrix.{material.name}.gear_{gear.number}",
                                       f"cannot be charged at a {stock_line:g} m stock line: {status}")
    aim = choose(AIMS, effects.landing, "scene.effects.landing")(furnace, material, gears, angles, falling_points,
                                                                 effects, ode_rtol)
    return BatchPlan(material, tuple(gears), angles, float(mass), aim)


def charge(furnace: Furnace, bed: BurdenBed, plans: Sequence[BatchPlan], stock_line: float, memory_depth: float,
           tolerance: float) -> tuple[BurdenBed, tuple[BatchRecord, ...]]:
    """Lay ``plans`` one after the other on ``bed`` at ``stock_line`` [m] (see :func:`lay_batch`)."""
    records = []
    for plan in plans:
        bed, record = lay_batch(furnace, bed, plan.material, plan.gears, plan.angles, plan.mass, plan.aim,
                                stock_line, memory_depth, tolerance)
        records.append(record)
    return bed, tuple(records)


@dataclass(frozen=True)
class WarmUp:
    """A fresh bed after warm-up charges.

    Attributes
    ----------
    bed : BurdenBed
        The bed the reported charge is laid on.
    charges : int
    surface_change : float or None [m]
        The largest change, across the radius, of the surface entering the next charge against
        the surface entering the last warm-up charge; None without warm-up charges.
    """

    bed: BurdenBed
    charges: int
    surface_change: float | None


def warm_up(furnace: Furnace, plans: Sequence[BatchPlan], stock_line: float, cells: int, charges: int,
            memory_depth: float, tolerance: float) -> WarmUp:
    """Lay ``charges`` charges of ``plans`` on a level bed at ``stock_line`` [m] of ``cells`` cells,
    so that the charge laid next lies on a surface shaped by the same matrix (docs/profile.md,
    "Charge, batches, dumps")."""
    bed = flat_bed(furnace, stock_line, cells)
    entering = None
    for _ in range(charges):
        entering = descend_to_stock_line(bed, furnace, stock_line)[0].top
        bed = charge(furnace, bed, plans, stock_line, memory_depth, tolerance)[0]
    if entering is None:
        return WarmUp(bed, 0, None)
    now = descend_to_stock_line(bed, furnace, stock_line)[0].top
    change = furnace.depth_of_volume(now) - furnace.depth_of_volume(entering)
    return WarmUp(bed, charges, float(np.max(np.abs(change))))


def closing_kind(sequences: Sequence[Sequence[str]], materials: Mapping[str, Material]) -> str:
    """The layer kind charged last in a charge: from the first sequence that charges both ore and
    coke (the run's matrix, then the furnace file's); ore when none does."""
    for sequence in sequences:
        kinds = [materials[m].kind for m in sequence]
        if {"ore", "coke"} <= set(kinds):
            return kinds[-1]
    return "ore"

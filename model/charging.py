"""Charging matrices: gears, their chute angles and ring counts (paper Sect. 3.4), and laying a batch.

A matrix such as ``O(42,40,38,35,31 / 3,3,3,3,2)`` lists, for one material, the chute angle of
each gear (superscripts) and how many chute revolutions, hence rings, are charged at it
(subscripts). The gears are charged in the order listed. A batch is laid ring by ring, each
ring a heap of the profile model (:mod:`burden.model.profile`) at its falling point on the current
surface.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .descent import BurdenBed, Descent, descend_to_stock_line, trim
from .errors import InvalidInput, PhysicallyImpossible
from .furnace import Furnace
from .materials import Material
from .profile import lay_heap, volume_between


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

    def with_gears(self, rows: Mapping[str, Sequence[tuple[int, float, int]]]) -> ChargingMatrix:
        """This matrix with the gears of each material in ``rows`` replaced by
        ``(gear, angle [rad], rings)`` entries; a new material is charged last."""
        gears = dict(self.gears)
        for material, entries in rows.items():
            gears[material] = tuple(Gear(int(n), float(a), r) for n, a, r in entries)
        return ChargingMatrix(gears, self.sequence + tuple(m for m in rows if m not in self.sequence))

    def rows(self):
        """``(material, gear)`` pairs in charging order."""
        return [(m, g) for m in self.sequence for g in self.gears[m]]


def check_gears(gears, field: str):
    """Refuse an empty gear list, repeated gear numbers, bad ring counts or angles."""
    if not gears:
        raise InvalidInput(field, "must hold at least one gear")
    numbers = [g.number for g in gears]
    if len(set(numbers)) != len(numbers):
        raise InvalidInput(field, f"repeats a gear number: {numbers}")
    for i, g in enumerate(gears):
        if not (isinstance(g.rings, (int, np.integer)) and 1 <= g.rings <= 100):
            raise InvalidInput(f"{field}[{i}].rings", f"must be an integer in [1, 100], got {g.rings!r}")
        if not (np.isfinite(g.chute_angle) and 0 <= g.chute_angle <= np.pi / 2):
            raise InvalidInput(f"{field}[{i}].angle", "must lie in [0, 90] deg")


def ring_angles(gears, angles=None):
    """Chute angle [rad] of every ring of a batch, in charging order.

    ``angles`` overrides the gears' nominal angles, one per gear (the corrected angles).
    """
    per_gear = np.array([g.chute_angle for g in gears]) if angles is None else np.asarray(angles, float)
    return np.repeat(per_gear, [g.rings for g in gears])


def ring_volume(mass: float, bulk_density: float, rings: int) -> float:
    """Volume of one ring [m^3]: batch mass / bulk density / rings of the batch (SPEC 6).

    Parameters
    ----------
    mass : float [kg]
    bulk_density : float [kg/m^3]
    rings : int
    """
    if not (np.isfinite(mass) and mass > 0):
        raise InvalidInput("batch_mass", f"must be a positive finite mass, got {mass!r}")
    return float(mass) / bulk_density / rings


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
        one nested heap, see :class:`Ring`), or found from the surface it lands on (``W``
        [m^3] on the grid).
    stock_line : float [m]
        Read at the stock rod; the bed descends to it first.
    memory_depth : float [m]
        Layers wholly below it are summarised (:func:`burden.model.descent.trim`).
    tolerance : float [-]
        Relative volume tolerance of each heap (Eq. 4).
    """
    bed, descent = descend_to_stock_line(bed, furnace, stock_line)
    per_ring = ring_volume(mass, material.bulk_density, sum(g.rings for g in gears))
    chute_angles = ring_angles(gears, angles)
    numbers = np.repeat([g.number for g in gears], [g.rings for g in gears]).tolist()
    outer = material.repose.outer(chute_angles).tolist()
    top, depth = bed.top, furnace.depth_of_volume(bed.top)
    rings = []
    for first, count in _heaps(numbers, chute_angles, aim):
        falling_point = float(aim(first, top) if callable(aim) else aim[first])
        alpha = float(chute_angles[first])
        if not math.isfinite(falling_point):
            raise PhysicallyImpossible(f"matrix.{material.name}.gear_{numbers[first]}",
                                       f"ring {first + 1} of the batch reaches no burden surface")
        heap = lay_heap(furnace, top, depth, count * per_ring, falling_point, material.repose.inner, outer[first],
                        tolerance)
        top, depth = heap.volume_coordinate, heap.depth
        rings.append(Ring(numbers[first], alpha, falling_point, heap.apex_depth, count * per_ring,
                          heap.residual, heap.iterations, count))
    laid = float(volume_between(bed.top, top, bed.cells))
    record = BatchRecord(material.name, material.kind, float(mass), float(mass) / material.bulk_density,
                         laid, tuple(rings), descent)
    return trim(bed.with_layer(top, material.name, material.kind), furnace, memory_depth), record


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
    surface_before: object
    surface: object
    batches: tuple[BatchRecord, ...]
    warmup_charges: int
    volume_tolerance: float

    @property
    def max_residual(self) -> float:
        return max(b.max_residual for b in self.batches)

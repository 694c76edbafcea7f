"""Burden descending model: uniform descent through throat and stack, and the layers (paper Sect. 2.1.3).

Uniform descent (Nishio and Ariyama): the whole bed moves down; in the throat straight down, in
the widening stack with every point keeping its fractional radius ``rho = r/r_w(z)``, so that
the volume between any two layer boundaries is conserved. With each boundary stored as the
volume coordinate ``W(rho) = Furnace.volume_above(z)`` (see :mod:`burden.model.profile`), a descent by
the volume ``dV`` is ``W -> W + dV`` on every boundary: exact and lossless.

:class:`BurdenBed` is the burden state: a base boundary and the top boundary of each layer
above it, oldest first. It is immutable, so a state can be kept, shared and reused safely.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .errors import InvalidInput, shown
from .furnace import Furnace
from .landing import BurdenSurface
from .materials import LAYER_KINDS
from .profile import grid_nodes, surface_radius, volume_between


@dataclass(frozen=True)
class BurdenBed:
    """The burden in the furnace: layer boundaries on a grid of fractional radius.

    Attributes
    ----------
    base : ndarray [m^3]
        ``W`` of the lowest boundary kept, on the ``cells + 1`` nodes of
        :func:`burden.model.profile.grid_nodes`.
    tops : ndarray [m^3], shape ``(layers, cells + 1)``
        ``W`` of the top of each layer, oldest first; each lies on or above the one below.
    materials : tuple of str
        The material of each layer.
    kinds : tuple of str
        ``"ore"`` or ``"coke"`` for each layer.
    dropped_layers : int
        Layers summarised away below the memory depth.
    dropped_volume : Mapping[str, float] [m^3]
        Their volume by kind.
    """

    base: np.ndarray
    tops: np.ndarray
    materials: tuple[str, ...] = ()
    kinds: tuple[str, ...] = ()
    dropped_layers: int = 0
    dropped_volume: Mapping[str, float] = field(default_factory=lambda: dict.fromkeys(LAYER_KINDS, 0.0))

    def __post_init__(self):
        base = np.array(self.base, dtype=float)
        tops = np.array(self.tops, dtype=float).reshape(-1, base.size)
        for array in (base, tops):
            array.flags.writeable = False
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "tops", tops)
        object.__setattr__(self, "materials", tuple(self.materials))
        object.__setattr__(self, "kinds", tuple(self.kinds))
        object.__setattr__(self, "dropped_volume", {k: float(self.dropped_volume.get(k, 0.0)) for k in LAYER_KINDS})
        _check_bed(self)

    def _derived(self, base: np.ndarray, tops: np.ndarray, materials: tuple[str, ...], kinds: tuple[str, ...],
                 dropped_layers: int, dropped_volume: dict[str, float]) -> BurdenBed:
        """A bed made from this one by the model's own steps (descent, a new layer, a trim): fresh
        or read-only arrays of this grid, finite since this bed's are, so ``__init__``'s copies and
        checks are skipped; they cost as much as the step itself."""
        for array in (base, tops):
            array.flags.writeable = False
        bed = object.__new__(BurdenBed)
        bed.__dict__.update(base=base, tops=tops, materials=materials, kinds=kinds, dropped_layers=dropped_layers,
                            dropped_volume=dropped_volume)
        return bed

    @property
    def cells(self) -> int:
        return self.base.size - 1

    @property
    def rho(self) -> np.ndarray:
        """Fractional radius ``r/r_w(z)`` [-] of the grid nodes."""
        return grid_nodes(self.cells)

    @property
    def top(self) -> np.ndarray:
        """``W`` [m^3] of the burden surface."""
        return self.tops[-1] if len(self.tops) else self.base

    @property
    def boundaries(self) -> np.ndarray:
        """``W`` [m^3] of every boundary, the base first, shape ``(layers + 1, cells + 1)``."""
        return np.concatenate((self.base[None, :], self.tops))

    def layer_volumes(self) -> np.ndarray:
        """Volume [m^3] of each layer, oldest first."""
        b = self.boundaries
        return volume_between(b[:-1], b[1:], self.cells)

    def surface(self, furnace: Furnace) -> BurdenSurface:
        """The top of the burden as physical radius (increasing) and depth [m]."""
        radius, depth = boundary_points(furnace, self.rho, self.top)
        return BurdenSurface(radius, depth)

    def with_layer(self, top, material: str, kind: str) -> BurdenBed:
        """This bed with one more layer whose top is ``top`` [m^3]."""
        top = np.asarray(top, dtype=float)
        if top.shape != self.base.shape or not np.logical_and.reduce(np.isfinite(top)):
            raise InvalidInput("top", f"must be {self.base.size} finite volume coordinates")
        if kind not in LAYER_KINDS:
            raise InvalidInput("kind", f"unknown layer kind {shown(kind)}; valid: {', '.join(LAYER_KINDS)}")
        return self._derived(self.base, np.concatenate((self.tops, top[None, :])), self.materials + (material,),
                             self.kinds + (kind,), self.dropped_layers, dict(self.dropped_volume))

    def to_dict(self) -> dict:
        """A JSON-safe copy (lists of finite floats, str, int); :meth:`from_dict` restores it exactly."""
        return {
            "cells": self.cells,
            "base_m3": self.base.tolist(),
            "tops_m3": self.tops.tolist(),
            "materials": list(self.materials),
            "kinds": list(self.kinds),
            "dropped_layers": self.dropped_layers,
            "dropped_volume_m3": dict(self.dropped_volume),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> BurdenBed:
        """The bed of :meth:`to_dict`; raise :class:`InvalidInput` for anything malformed."""
        try:
            cells = int(data["cells"])
            base = np.asarray(data["base_m3"], dtype=float)
            tops = np.asarray(data["tops_m3"], dtype=float)
            if tops.size == 0:
                tops = tops.reshape(0, base.size)
            if base.shape != (cells + 1,) or tops.ndim != 2 or tops.shape[1] != cells + 1:
                raise ValueError("boundary arrays do not match the grid")
            return cls(base, tops, tuple(data["materials"]), tuple(data["kinds"]), int(data["dropped_layers"]),
                       dict(data["dropped_volume_m3"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidInput("bed", f"not a burden bed: {exc}") from None


def _check_bed(bed: BurdenBed):
    grid_nodes(bed.cells)
    layers = len(bed.tops)
    if len(bed.materials) != layers or len(bed.kinds) != layers:
        raise InvalidInput("bed", f"{layers} layers but {len(bed.materials)} materials and {len(bed.kinds)} kinds")
    unknown = set(bed.kinds) - set(LAYER_KINDS)
    if unknown:
        raise InvalidInput("bed.kinds", f"unknown layer kinds {sorted(unknown)}; valid: {', '.join(LAYER_KINDS)}")
    if not (np.isfinite(bed.base).all() and np.isfinite(bed.tops).all()):
        raise InvalidInput("bed", "boundaries must be finite")
    if bed.dropped_layers < 0 or not all(np.isfinite(v) and v >= 0 for v in bed.dropped_volume.values()):
        raise InvalidInput("bed.dropped", "must be non-negative and finite")


def flat_bed(furnace: Furnace, depth: float, cells: int) -> BurdenBed:
    """A bed with no layers and a level surface at ``depth`` [m] on ``cells`` radial cells."""
    if not np.isfinite(depth):
        raise InvalidInput("depth", "must be finite")
    level = np.full(len(grid_nodes(cells)), float(furnace.volume_above(depth)))
    return BurdenBed(level, np.empty((0, level.size)))


def boundary_points(furnace: Furnace, rho, volume_coordinate):
    """Radius and depth [m] of a boundary given as ``W`` [m^3] on rays of fractional radius ``rho``."""
    depth = furnace.depth_of_volume(volume_coordinate)
    return surface_radius(furnace, rho, depth), depth


def descend(bed: BurdenBed, volume: float) -> BurdenBed:
    """The bed after a uniform descent that makes room for ``volume`` [m^3] at the top (Nishio and Ariyama's
    uniform descent, paper Sect. 2.1.3)."""
    if not (np.isfinite(volume) and volume >= 0):
        raise InvalidInput("descent_volume", f"must be a finite volume >= 0, got {shown(volume)}")
    if volume == 0:
        return bed
    return bed._derived(bed.base + volume, bed.tops + volume, bed.materials, bed.kinds, bed.dropped_layers,
                        dict(bed.dropped_volume))


def stock_rod_volume(bed: BurdenBed, furnace: Furnace, depth: float) -> float:
    """``W`` [m^3] of the surface on the ray through the stock rod's point at ``depth`` [m]."""
    rho_rod = furnace.stock_rod_radius / float(furnace.wall_radius(depth))
    return float(np.interp(rho_rod, bed.rho, bed.top))


@dataclass(frozen=True)
class Descent:
    """How the bed descended before a batch.

    Attributes
    ----------
    volume : float [m^3]
        The volume the bed moved down by.
    stock_line : float [m]
        The stock line it descended to, read at the stock rod.
    surface_depth : float [m]
        The surface at the stock rod before the descent.
    shortfall : float [m]
        How far the surface at the rod already lay below the stock line (then nothing moves:
        the bed never rises); 0 otherwise.
    """

    volume: float
    stock_line: float
    surface_depth: float
    shortfall: float


def descend_to_stock_line(bed: BurdenBed, furnace: Furnace, stock_line: float) -> tuple[BurdenBed, Descent]:
    """Descend until the surface at the stock-rod radius is at ``stock_line`` [m].

    The bed descends between charges until the stock rod reads the stock line again (docs/profile.md,
    "Descent": the paper corrects both batches of a charge for one stock line).

    The volume is exact: after ``W -> W + dV`` the ray through the rod's point at the stock
    line carries ``W(stock_line)``. A surface already below the stock line stays where it is.
    """
    return descend_for_charge(bed, furnace, stock_line)[:2]


def descend_for_charge(bed: BurdenBed, furnace: Furnace, stock_line: float) -> tuple[BurdenBed, Descent, np.ndarray]:
    """:func:`descend_to_stock_line`, and the depth [m] on the grid of the surface it leaves, which
    a charge lays its heaps on: the surfaces before and after the descent are taken to depths in
    one evaluation."""
    volume = float(furnace.volume_above(stock_line)) - stock_rod_volume(bed, furnace, stock_line)
    top = bed.top if volume < 0 else np.concatenate((bed.top[None, :], bed.top[None, :] + volume))
    radius, depth = boundary_points(furnace, bed.rho, top)
    before = BurdenSurface(radius, depth) if volume < 0 else BurdenSurface(radius[0], depth[0])
    surface_depth = float(before.depth_at(furnace.stock_rod_radius))
    if volume < 0:
        return bed, Descent(0.0, stock_line, surface_depth, max(surface_depth - stock_line, 0.0)), depth
    return descend(bed, volume), Descent(volume, stock_line, surface_depth, 0.0), depth[1]


KEPT_ON_TOP = 2
"""Layers :func:`trim` always keeps, so that the last charge stays whole at any stock line."""


def trim(bed: BurdenBed, furnace: Furnace, memory_depth: float) -> BurdenBed:
    """Summarise the layers that lie wholly below ``memory_depth`` [m]: memory stays bounded.

    Their volumes are added to ``dropped_volume`` by kind and the top of the highest of them
    becomes the new base. The top :data:`KEPT_ON_TOP` layers are always kept.
    """
    floor = float(furnace.volume_above(memory_depth))
    candidates = bed.tops[:max(len(bed.tops) - KEPT_ON_TOP, 0)]
    below = (np.minimum.reduce(candidates, axis=1) >= floor).nonzero()[0] if len(candidates) else ()
    if len(below) == 0:
        return bed
    last = int(below[-1]) + 1
    volumes = bed.layer_volumes()[:last]
    dropped = dict(bed.dropped_volume)
    for kind, volume in zip(bed.kinds[:last], volumes):
        dropped[kind] += float(volume)
    return bed._derived(bed.tops[last - 1], bed.tops[last:], bed.materials[last:], bed.kinds[last:],
                        bed.dropped_layers + last, dropped)


@dataclass(frozen=True)
class LayerStructure:
    """The layers kept in the bed, as physical boundaries (the ``layers`` output).

    Attributes
    ----------
    radius, depth : ndarray [m], shape ``(layers + 1, cells + 1)``
        Every boundary, the base first; each row's radius rises from the axis to the wall.
    materials, kinds : tuple of str
        Of each layer, oldest first (layer ``i`` lies between boundaries ``i`` and ``i + 1``).
    volume : ndarray [m^3]
        Of each layer.
    dropped_layers : int
    dropped_volume : Mapping[str, float] [m^3]
    memory_depth : float [m]
    """

    radius: np.ndarray
    depth: np.ndarray
    materials: tuple[str, ...]
    kinds: tuple[str, ...]
    volume: np.ndarray
    dropped_layers: int
    dropped_volume: Mapping[str, float]
    memory_depth: float


def layer_structure(bed: BurdenBed, furnace: Furnace, memory_depth: float) -> LayerStructure:
    """The bed's boundaries in physical coordinates."""
    radius, depth = boundary_points(furnace, bed.rho[None, :], bed.boundaries)
    return LayerStructure(radius, depth, bed.materials, bed.kinds, bed.layer_volumes(), bed.dropped_layers,
                          dict(bed.dropped_volume), memory_depth)


def total_volume(bed: BurdenBed) -> float:
    """Volume [m^3] of all the layers kept."""
    return float(volume_between(bed.base, bed.top, bed.cells))


__all__ = ["BurdenBed", "Descent", "LayerStructure", "boundary_points", "descend", "descend_for_charge",
           "descend_to_stock_line", "flat_bed", "layer_structure", "stock_rod_volume", "total_volume", "trim"]

"""The particle/spring net as plain arrays.

Positions are in units of the cell size ``a`` in the engines (``Simulation.net``) and in scene units
(the cell scaled by ``a``) outside them (``Simulation.state``): :meth:`NetState.scaled` turns one
into the other.  ``on_faces`` and ``on_segments`` are bit masks of the elements that hold a particle:
the mirrors it lies on (and a face particle's own face) and the segments it lies on, derived from its
constraint, for fixed particles from where they are.  A face that is no mirror only bounds the free
particles and is in no mask, so a line particle's masks are the same whichever faces contain its
line.  The masks drive the topology rules and the seam map of the reflection.

A NetState's and a Patch's arrays are read-only (made so when the state is built): an edit makes
new arrays and a new state (``dataclasses.replace``), never changes one in place.  So a read-only
array's identity is its version, and the caches that key on it (:func:`same_array`: the constraint
groups here, the projection plans, the Newton ordering, the soap engine's published net) cannot
outlive what they were built from.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from .cells import FACE, FIXED, FREE, SEGMENT, Cell
from .mesh import edges_of


def frozen(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (in place) and returned."""
    array.flags.writeable = False
    return array


def same_array(cached, array: np.ndarray) -> bool:
    """Whether ``array`` is the array ``cached`` and read-only: then a cache built from it still holds
    (a writable array may have changed since, so it never matches)."""
    return cached is array and not array.flags.writeable


@dataclass
class NetState:
    positions: np.ndarray  # (n, 3) float64
    velocities: np.ndarray  # (n, 3) float64, the last move
    kind: np.ndarray  # (n,) int8: FREE, FIXED, FACE, SEGMENT
    constraint: np.ndarray  # (n,) int32: face or segment index, -1 for free and fixed
    on_faces: np.ndarray  # (n,) int64 bit mask
    on_segments: np.ndarray  # (n,) int64 bit mask
    triangles: np.ndarray  # (t, 3) int32, counter-clockwise on the base plane
    springs: np.ndarray  # (e, 2) int32, i < j, sorted
    rest_lengths: np.ndarray  # (e,) float64
    _groups: tuple = field(default=None, repr=False, compare=False)  # (kind, constraint, groups)

    def __post_init__(self):
        for name in STATE_ARRAYS:
            frozen(getattr(self, name))

    @property
    def particle_count(self) -> int:
        return len(self.positions)

    @property
    def spring_count(self) -> int:
        return len(self.springs)

    def copy(self) -> "NetState":
        return NetState(**{name: getattr(self, name).copy() for name in STATE_ARRAYS})

    def scaled(self, factor: float) -> "NetState":
        """The net with every length times ``factor`` (LENGTH_ARRAYS new, the other arrays shared)."""
        return replace(self, **{name: getattr(self, name) * factor for name in LENGTH_ARRAYS})

    def constraint_groups(self) -> dict:
        """Particle indices per (kind, constraint), cached for these kind and constraint arrays."""
        kind, constraint = self.kind, self.constraint
        cached = self._groups
        if cached is None or not (same_array(cached[0], kind) and same_array(cached[1], constraint)):
            groups = {}
            for k in (FACE, SEGMENT):
                sel = np.flatnonzero(kind == k)
                for cid in np.unique(constraint[sel]):
                    groups[(k, int(cid))] = sel[constraint[sel] == cid]
            groups[(FREE, -1)] = np.flatnonzero(kind == FREE)
            groups[(FIXED, -1)] = np.flatnonzero(kind == FIXED)
            self._groups = cached = (kind, constraint, groups)
        return cached[2]


@dataclass(frozen=True)
class Patch:
    """The net the soap solver works on (the solved part of the patch), as plain arrays.

    Its arrays are read-only (every edit makes new ones), so an array's identity is its version:
    the remeshing and projection caches key on it.
    """

    positions: np.ndarray  # (n, 3) float64
    triangles: np.ndarray  # (t, 3) int32, counter-clockwise seen from the surface's front
    kind: np.ndarray  # (n,) int8: FREE, FIXED, FACE, SEGMENT
    constraint: np.ndarray  # (n,) int32: face or segment index, -1 for free and fixed
    mask: np.ndarray  # (n,) int64: the elements each particle lies on, faces then segments
    # (shape.ElementGeometry.combined_mask)
    target: np.ndarray | None = None  # (n,) float64: the remeshing's target length factors (core/sizing.py),
    # None for uniform spacing

    def __post_init__(self):
        for name in PATCH_ARRAYS:
            value = getattr(self, name)
            if value is not None:
                frozen(value)

    def with_positions(self, positions: np.ndarray) -> "Patch":
        return replace(self, positions=positions)

    def kept(self, keep: np.ndarray) -> "Patch":
        """The patch of the particles ``keep`` (bool, (n,)); no triangle may use another."""
        new_index = np.cumsum(keep) - 1
        return Patch(self.positions[keep], new_index[self.triangles].astype(np.int32), self.kind[keep],
                     self.constraint[keep], self.mask[keep], None if self.target is None else self.target[keep])


STATE_ARRAYS = tuple(f.name for f in fields(NetState) if not f.name.startswith("_"))  # what a snapshot keeps
LENGTH_ARRAYS = ("positions", "velocities", "rest_lengths")  # the state arrays that are lengths
PATCH_ARRAYS = tuple(f.name for f in fields(Patch))


def element_masks(cell: Cell, kind: np.ndarray, constraint: np.ndarray, positions_in_a: np.ndarray):
    """Face and segment bit masks for particles with these constraints (positions in units of a): a
    face particle's face, the mirrors a segment or fixed particle lies on, and its segments."""
    n = len(kind)
    on_faces = np.zeros(n, np.int64)
    on_segments = np.zeros(n, np.int64)
    face = kind == FACE
    on_faces[face] = np.left_shift(1, constraint[face].astype(np.int64))
    seg = kind == SEGMENT
    on_faces[seg] = cell.segment_mirror_mask[constraint[seg]]
    on_segments[seg] = np.left_shift(1, constraint[seg].astype(np.int64))
    for i in np.flatnonzero(kind == FIXED):
        on_faces[i] = cell.faces_containing(positions_in_a[i]) & cell.mirror_bits
        on_segments[i] = cell.segments_containing(positions_in_a[i])
    return on_faces, on_segments


def seed_state(cell: Cell, size: float, hold_feature_line: bool, rest_length: float) -> NetState:
    """The cell's seed net: its particles (scaled by ``size``) and seed triangles."""
    pos = np.array([p.position for p in cell.seed]) * size
    kind = np.array([p.kind for p in cell.seed], np.int8)
    cid = np.array([p.constraint for p in cell.seed], np.int32)
    if hold_feature_line:
        on_line = np.array([p.on_feature_line for p in cell.seed])
        kind[on_line] = SEGMENT
        cid[on_line] = cell.feature_line
    on_faces, on_segments = element_masks(cell, kind, cid, pos / size)
    tris = cell.seed_triangles.copy()
    springs = edges_of(tris)
    return NetState(
        positions=pos,
        velocities=np.zeros_like(pos),
        kind=kind,
        constraint=cid,
        on_faces=on_faces,
        on_segments=on_segments,
        triangles=tris,
        springs=springs,
        rest_lengths=np.full(len(springs), float(rest_length)),
    )

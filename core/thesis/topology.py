"""Which particles are joined: the thesis's projected Delaunay, made a valid patch, and growth edits.

The thesis (section 3.5, appendix II) joins particles by a 2D Delaunay triangulation of their
projection on the cell's base plane.  P's projection along x is not convex (docs/cells.md): its sides
on the mirrors x = y and x = z are concave, and the particles sliding on those mirrors zigzag in
it, so a plain Delaunay adds triangles outside the patch and pinches its boundary.  The product
therefore triangulates in the cell's *chart*: the base plane straightened so that the mirrors the
patch spans between become straight sides.  For a pair of opposite faces (f0, f1) with distances
d0, d1 of a point from their planes, the chart coordinate is d0 / (d0 + d1): 0 on f0, 1 on f1.
P's chart, from the pairs (y = 0, x = y) and (x = z, z = a/2), maps the patch onto the unit
square with its four boundary sides on the square's sides; a cell whose base-plane projection is
already convex (D) uses the base plane itself.  Then the rules that make it a patch:

1. a triangle whose three particles lie on one mirror plane is removed (it lies flat in the
   mirror, outside the patch: in the chart, three particles on one side);
2. a particle left in no triangle has left the patch and is dropped (never a fixed one);
3. a triangle with an angle under 15 degrees (in 3D) has its longest edge flipped when that
   makes both new triangles better and keeps the chart triangulation valid, else it is kept --
   never removed, which would leave a hole;
4. a fold (a triangle whose orientation in the chart is reversed) cannot survive a pass: the
   Delaunay re-triangulates, and the flips of rule 3 only act on convex quadrilaterals.
   ``disk.check_disk`` (the model's) asserts it with the other disk invariants.
"""

from __future__ import annotations

import numpy as np

from ..model.cells import FACE, FIXED, FREE, SEGMENT, Cell
from ..model.errors import TopologyError
from ..model.disk import chart_coordinates
from ..model.mesh import edges_of, lowest_bit, signed_areas_2d, triangle_angles
from ..model.state import NetState

MIN_ANGLE_DEG = 15.0




def delaunay_patch(cell: Cell, state: NetState, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of the chart's Delaunay with rule 1 applied, and the particles they use."""
    from scipy.spatial import Delaunay  # imported here: costs 0.1-0.2 s, only the thesis mode needs it

    with np.errstate(invalid="ignore"):
        p2 = chart_coordinates(cell, state.positions, size)
    if not np.isfinite(p2).all():  # on both faces of a chart pair (their common edge): no chart point
        raise TopologyError("a particle reached an edge where two faces of the chart meet; the net has no "
                            "projected triangulation there")
    tris = Delaunay(p2).simplices.astype(np.int32)
    reversed_ = signed_areas_2d(p2, tris) < 0
    tris[reversed_] = tris[reversed_][:, [0, 2, 1]]
    f = state.on_faces
    on_one_mirror = (f[tris[:, 0]] & f[tris[:, 1]] & f[tris[:, 2]] & cell.mirror_bits) != 0
    degenerate = np.abs(signed_areas_2d(p2, tris)) <= 1e-14
    tris = tris[~on_one_mirror & ~degenerate]
    used = np.zeros(state.particle_count, bool)
    used[tris.ravel()] = True
    return tris, used


def improve_thin_triangles(cell: Cell, positions: np.ndarray, triangles: np.ndarray, size: float) -> np.ndarray:
    """Rule 3: flip the longest edge of triangles with an angle under 15 degrees where it helps."""
    angles = triangle_angles(positions, triangles)
    thin = np.flatnonzero(angles.min(axis=1) < MIN_ANGLE_DEG)
    if len(thin) == 0:
        return triangles
    tris = triangles.copy()
    p2 = chart_coordinates(cell, positions, size)
    owner = {}
    for t, tri in enumerate(tris):
        for k in range(3):
            owner[(tri[k], tri[(k + 1) % 3])] = t
    for t in thin:
        tri = tris[t]
        ang = triangle_angles(positions, tri[None])[0]
        if ang.min() >= MIN_ANGLE_DEG:
            continue  # an earlier flip already fixed it
        k = int(np.argmax(ang))  # the longest edge is opposite the largest angle
        a, b, c = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
        other = owner.get((c, b))
        if other is None:
            continue  # boundary edge: keep the triangle
        o = tris[other]
        d = o[(list(o).index(c) + 2) % 3]
        new = np.array([[a, b, d], [a, d, c]], np.int32)
        if (signed_areas_2d(p2, new) <= 0).any():
            continue  # the quadrilateral is not convex in the chart
        if triangle_angles(positions, new).min() <= min(ang.min(), triangle_angles(positions, o[None]).min()):
            continue
        for tri_old in (tris[t], tris[other]):
            for m in range(3):
                owner.pop((tri_old[m], tri_old[(m + 1) % 3]), None)
        tris[t], tris[other] = new
        for idx in (t, other):
            for m in range(3):
                owner[(tris[idx][m], tris[idx][(m + 1) % 3])] = idx
    return tris






def keep_particles(state: NetState, keep: np.ndarray, triangles: np.ndarray) -> NetState:
    """The state restricted to particles ``keep`` (bool), with ``triangles`` given in old indices."""
    if (state.kind[~keep] == FIXED).any():
        raise TopologyError("a fixed particle fell out of the triangulation")
    new_index = np.cumsum(keep) - 1
    tris = new_index[triangles].astype(np.int32)
    springs = edges_of(tris)
    return NetState(
        positions=state.positions[keep],
        velocities=state.velocities[keep],
        kind=state.kind[keep],
        constraint=state.constraint[keep],
        on_faces=state.on_faces[keep],
        on_segments=state.on_segments[keep],
        triangles=tris,
        springs=springs,
        rest_lengths=np.zeros(len(springs)),
    )






def split_constraints(state: NetState, springs: np.ndarray, boundary: np.ndarray, held_segments: int):
    """Kind and constraint of particles inserted at the middle of ``springs``.

    On a held segment both ends share: that segment; a boundary spring: the face both ends lie on;
    otherwise free.
    """
    i, j = springs[:, 0], springs[:, 1]
    kind = np.full(len(springs), FREE, np.int8)
    cid = np.full(len(springs), -1, np.int32)
    common_face = state.on_faces[i] & state.on_faces[j]
    on_face = boundary & (common_face != 0)
    kind[on_face] = FACE
    cid[on_face] = lowest_bit(common_face[on_face])
    common_seg = state.on_segments[i] & state.on_segments[j] & held_segments
    on_seg = common_seg != 0
    kind[on_seg] = SEGMENT
    cid[on_seg] = lowest_bit(common_seg[on_seg])
    return kind, cid


def removable_end(state: NetState, i: int, j: int) -> int:
    """Which end of a too-short spring i-j may go (-1: neither).

    Never a fixed particle; a face or segment particle only when the other end lies on the same
    face or segment, so the boundary stays covered; a free end is preferred.
    """
    for a in (i, j):
        if state.kind[a] == FREE:
            return a
    for a, b in ((i, j), (j, i)):
        if state.kind[a] == FACE and state.on_faces[b] & (1 << int(state.constraint[a])):
            return a
        if state.kind[a] == SEGMENT and state.on_segments[b] & (1 << int(state.constraint[a])):
            return a
    return -1

"""Thickness: the surface as a shell of two offset sheets ``x ± (t/2)·n``, closed by rims where it ends.

The normals are the seam normals (``core.symmetry.seam_normals``): they lie in every mirror and are
perpendicular to every half-turn line, so copy ``g`` of an offset sheet meets its neighbour's offset
sheet exactly at the seam.  A seam between copies is therefore no boundary of the solid; rims are
needed only where the shown module or lattice really ends: on the patch's boundary edges fixed by
generator ``s`` in copy ``g`` of module ``m`` when the neighbour across ``s`` is not shown.

A rim lies in its mirror plane (both offsets of a mirror vertex do).  Faces are wound outwards: the
``+`` sheet along the normals, the ``-`` sheet reversed, the rims between them; ``side`` is +1, -1 and
2 on them (which labyrinth a face looks into; a renderer colours by it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.cells import Cell
from ..model.mesh import boundary_edge_triangles, edge_lengths, edges_of
from ..model.state import NetState
from .symmetry import WeldedMesh, fixed_vertex_mask, module_flips, seam_normals, symmetry_group

SIDE_PLUS, SIDE_MINUS, SIDE_RIM = 1, -1, 2  # a bare surface has no side attribute (reads 0)


@dataclass(frozen=True)
class Solid:
    vertices: np.ndarray  # (2n, 3): the + sheet, then the - sheet
    faces: np.ndarray  # (2f + 2b, 3) int: + sheet, - sheet, rims (two triangles per boundary edge)
    side: np.ndarray  # (faces,) int8: SIDE_PLUS, SIDE_MINUS, SIDE_RIM


def directed_boundary(triangles: np.ndarray) -> np.ndarray:
    """(b, 2) the boundary edges of a triangle mesh, each directed as its one triangle runs it."""
    edges, tri = boundary_edge_triangles(triangles)
    t = np.asarray(triangles, np.int64)[tri]
    forward = ((t == edges[:, :1]) & (np.roll(t, -1, axis=1) == edges[:, 1:])).any(axis=1)
    return np.where(forward[:, None], edges, edges[:, ::-1])


def boundary_generators(cell: Cell, state: NetState, boundary: np.ndarray) -> np.ndarray:
    """(b,) for each boundary edge of the patch the generator whose mirror or line holds both its
    ends (the copy across it continues the surface there), or -1 for an edge on none."""
    gen = np.full(len(boundary), -1, np.int64)
    for s in range(len(cell.generators)):
        fixed = fixed_vertex_mask(cell, state.on_faces, state.on_segments, s)
        gen[(gen < 0) & fixed[boundary[:, 0]] & fixed[boundary[:, 1]]] = s
    return gen


def module_grid(counts) -> np.ndarray:
    """(M, 3) the module positions of a lattice, in the order ``reflect`` numbers them."""
    return np.stack(np.unravel_index(np.arange(int(np.prod(counts))), tuple(counts)), axis=1).astype(np.int64)


def open_copies(cell: Cell, counts, level: str) -> np.ndarray:
    """(k, 3) int rows (module, group element, generator): the copies whose edges on that generator
    end the shown structure.  ``level``: 'PATCH' (only copy 0 is shown: every generator is open),
    'MODULE' or 'LATTICE' (open where the neighbour across the generator is outside the shown box)."""
    group = symmetry_group(cell)
    n_gen = len(cell.generators)
    if level == "PATCH":
        return np.array([(0, 0, s) for s in range(n_gen)], np.int64).reshape(-1, 3)
    grid = module_grid(counts if level == "LATTICE" else (1, 1, 1))
    shape = grid.max(axis=0) + 1
    rows = []
    for g, s, _, t in group.relations:
        target = grid + group.translations[t]
        outside = ~((target >= 0) & (target < shape)).all(axis=1)
        for m in np.flatnonzero(outside):
            rows.append((m, g, s))
    return np.array(sorted(rows), np.int64).reshape(-1, 3)


def copy_signs(cell: Cell, state: NetState, counts) -> np.ndarray:
    """(M*G,) +1 or -1: copy ``m*G + g`` of a normal is ``sign * R_g n`` on the welded structure
    (det of the copy's rotation, times -1 where its winding is reversed)."""
    group = symmetry_group(cell)
    grid = module_grid(counts)
    flip = module_flips(cell, group, state.on_faces, state.on_segments, grid)
    det = np.sign(np.linalg.det(group.matrices[:, :3, :3]))
    reverse = group.parity[None, :] ^ flip[:, None]
    return (det[None, :] * (1 - 2 * reverse)).ravel()


def thicken(vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray, boundary: np.ndarray,
            thickness: float) -> Solid:
    """The two sheets ``vertices ± (t/2)·normals`` joined along ``boundary`` (directed edges as the
    faces run them): a closed, consistently wound solid when ``boundary`` is all of the mesh's."""
    n, f, b = len(vertices), len(faces), len(boundary)
    half = 0.5 * thickness * normals
    out = np.empty((2 * n, 3))
    np.add(vertices, half, out=out[:n])
    np.subtract(vertices, half, out=out[n:])
    faces = np.asarray(faces)
    all_faces = np.empty((2 * f + 2 * b, 3), faces.dtype if 2 * n < 2**31 else np.int64)  # int32 stays int32
    all_faces[:f] = faces
    all_faces[f:2 * f] = faces[:, ::-1]
    all_faces[f:2 * f] += n
    a, c = boundary[:, 0], boundary[:, 1]
    # the + sheet runs a->c, so the rim runs c->a on it and a'->c' on the - sheet
    rims = all_faces[2 * f:].reshape(b, 2, 3)
    rims[:, 0, 0], rims[:, 0, 1], rims[:, 0, 2] = c, a, a + n
    rims[:, 1, 0], rims[:, 1, 1], rims[:, 1, 2] = c, a + n, c + n
    side = np.empty(2 * f + 2 * b, np.int8)
    side[:f], side[f:2 * f], side[2 * f:] = SIDE_PLUS, SIDE_MINUS, SIDE_RIM
    return Solid(out, all_faces, side)


def welded_normals(cell: Cell, state: NetState, welded: WeldedMesh, counts) -> np.ndarray:
    """(n, 3) unit normals of the welded lattice: each vertex's patch seam normal through its copy."""
    group = symmetry_group(cell)
    rotated = np.einsum("gij,vj->gvi", group.matrices[:, :3, :3], seam_normals(cell, state))  # (G, V, 3): small
    m, g, v = welded.source.T
    sign = copy_signs(cell, state, counts)[m * group.order + g]
    return sign[:, None] * rotated[g, v]


def shell_patch(cell: Cell, state: NetState, thickness: float, positions: np.ndarray | None = None) -> Solid:
    """The patch's two sheets without rims (the stack adds the rims of :func:`patch_rims` where the
    shown structure ends)."""
    x = state.positions if positions is None else positions
    return thicken(x, seam_normals(cell, state, x), state.triangles, np.empty((0, 2), np.int64), thickness)


def patch_rims(cell: Cell, state: NetState, thickness: float, positions: np.ndarray | None = None):
    """(vertices (4b, 3), quads as triangles (2b, 3), generator of each triangle (2b,)): the rim
    quad of every boundary edge of the patch, own vertices (the rims are flat, shaded apart from the
    sheets), wound outwards from the patch's shell."""
    x = state.positions if positions is None else positions
    normals = seam_normals(cell, state, x)
    boundary = directed_boundary(state.triangles)
    gen = boundary_generators(cell, state, boundary)
    a, b = boundary[:, 0], boundary[:, 1]
    half = 0.5 * thickness * normals
    # per edge: b+, a+, a-, b-  (indices 0..3 of its four vertices)
    verts = np.stack([x[b] + half[b], x[a] + half[a], x[a] - half[a], x[b] - half[b]], axis=1).reshape(-1, 3)
    base = 4 * np.arange(len(boundary))[:, None]
    tris = np.stack([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
    return verts, tris, np.repeat(gen, 2)


def thickness_bound(cell: Cell, state: NetState, size: float) -> float:
    """The largest thickness whose offset sheets cannot fold: the smallest radius of normal
    curvature along the patch's edges (each sheet moves t/2 off the surface, and folds once t/2
    reaches the focal distance 1/|kappa|; the bound keeps t/2 within half of it)."""
    x = state.positions
    n = seam_normals(cell, state)
    e = edges_of(state.triangles)
    if not len(e):
        return float(size)
    d = x[e[:, 1]] - x[e[:, 0]]
    length2 = np.maximum(edge_lengths(x, e) ** 2, 1e-300)
    kappa = np.abs(2.0 * np.einsum("ij,ij->i", n[e[:, 1]] - n[e[:, 0]], d) / length2)
    k_max = float(kappa.max(initial=0.0))
    return float(size) if k_max <= 0 else min(float(size), 1.0 / k_max)


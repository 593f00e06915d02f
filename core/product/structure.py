"""The welded module or lattice as the flat arrays a mesh is made of, built from the patch by the seam map.

Vertices, triangles, edges and each corner's edge (what Blender calls ``position``, ``.corner_vert``,
``.edge_verts`` and ``.corner_edge``), so a mesh needs no edge search of its own: the edges of copy
``c`` are the patch's edges through ``WeldedMesh.index``; only the patch's boundary edges can be
shared by two copies (a seam), so only those are matched, and one that stays unmatched is where the
structure ends.  With a thickness, the structure is the closed solid of ``core.shell.thicken``:
both sheets, and rims on exactly those open edges, with their edges (one upright per boundary
vertex, one diagonal per rim quad).  Every big array is int32 or float32, built once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.cells import Cell
from ..model.mesh import edge_incidence
from .shell import copy_signs, directed_boundary, thicken, welded_normals
from ..model.state import NetState
from .symmetry import WeldedMesh, reflect, symmetry_group

REVERSED = [1, 0, 2]  # the corner edges of a triangle run backwards (v2, v1, v0)


@dataclass(frozen=True)
class StructureMesh:
    vertices: np.ndarray  # (n, 3) float32
    faces: np.ndarray  # (f, 3) int32, wound outwards (thick) or as the welded surface
    edges: np.ndarray  # (e, 2) int32
    corner_edges: np.ndarray  # (f, 3) int32: the edge from corner k to corner k+1 of each face
    side: np.ndarray | None  # (f,) int8 with a thickness (core.shell SIDE_*), else None
    surface_edges: int  # the first edges are the surface's own (the struts) ...
    surface_vertices: np.ndarray  # ... between these (n0, 3) float32 points: the welded surface's vertices


def _patch_edges(triangles: np.ndarray):
    """(E, 2) patch edges, (E,) True on the boundary, (t, 3) the edge of each triangle's corner k->k+1."""
    edges, uses, _ = edge_incidence(triangles)
    n = int(triangles.max(initial=0)) + 1
    key = edges[:, 0] * n + edges[:, 1]
    a, b = triangles, np.roll(triangles, -1, axis=1)
    corner = np.searchsorted(key, np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b))
    return edges, uses == 1, corner


def triangle_mesh(vertices: np.ndarray, triangles: np.ndarray) -> StructureMesh:
    """Any triangle mesh as mesh arrays, its edges and corner edges found from its triangles."""
    tris = np.asarray(triangles, np.int64)
    edges, _, corner = _patch_edges(tris)
    vertices = np.asarray(vertices, np.float32)
    return StructureMesh(vertices, tris.astype(np.int32), edges.astype(np.int32), corner.astype(np.int32), None,
                         len(edges), vertices)


def patch_mesh(state: NetState) -> StructureMesh:
    """The patch alone as mesh arrays (its own edges and corner edges)."""
    return triangle_mesh(state.positions, state.triangles)


def structure_mesh(cell: Cell, state: NetState, size: float, counts=(1, 1, 1), thickness: float = 0.0,
                   welded: WeldedMesh | None = None) -> StructureMesh:
    """The welded module or lattice (``counts``), as a surface or (``thickness`` > 0) a closed solid."""
    if welded is None:
        welded = reflect(cell, state, size, counts)
    group = symmetry_group(cell)
    G = group.order
    C = len(welded.index)  # copies, m * G + g
    tris = state.triangles.astype(np.int64)
    pe, boundary, corner = _patch_edges(tris)
    inner = np.flatnonzero(~boundary)
    outer = np.flatnonzero(boundary)
    rank = np.empty(len(pe), np.int64)
    rank[inner] = np.arange(len(inner))
    det = np.sign(np.linalg.det(group.matrices[np.arange(C) % G, :3, :3]))
    reverse = copy_signs(cell, state, counts) * det < 0  # the copy's triangles run reversed
    # the patch's boundary edges in every copy, matched where two copies share one (a seam)
    ends = welded.index[:, pe[outer]]  # (C, b, 2)
    n0 = len(welded.vertices)
    key = np.minimum(ends[..., 0], ends[..., 1]) * n0 + np.maximum(ends[..., 0], ends[..., 1])
    shared, first, seam_id, uses = np.unique(key.ravel(), return_index=True, return_inverse=True, return_counts=True)
    seam_id = seam_id.reshape(C, len(outer))
    n_inner = C * len(inner)
    edge_id = np.empty((C, len(pe)), np.int64)  # patch edge e of copy c -> structure edge
    edge_id[:, inner] = np.arange(C)[:, None] * len(inner) + rank[inner][None]
    edge_id[:, outer] = n_inner + seam_id
    edges = np.empty((n_inner + len(shared), 2), np.int32)
    edges[:n_inner] = welded.index[:, pe[inner]].reshape(-1, 2)
    edges[n_inner:] = np.stack([shared // n0, shared % n0], axis=1)

    corner_edges = np.empty((C, len(tris), 3), np.int32)
    for c in range(C):  # copy by copy: a reversed copy runs v2, v1, v0, so its edges are e12, e01, e20
        ids = edge_id[c][corner]
        corner_edges[c] = ids[:, REVERSED] if reverse[c] else ids
    corner_edges = corner_edges.reshape(-1, 3)
    faces = welded.faces.astype(np.int32)
    surface_vertices = welded.vertices.astype(np.float32)
    if thickness <= 0:
        return StructureMesh(surface_vertices, faces, edges, corner_edges, None, len(edges), surface_vertices)

    # open edges (used by one copy), directed as their copy's face runs them
    once = np.flatnonzero(uses == 1)
    c_of, b_of = np.unravel_index(first[once], (C, len(outer)))
    a, b = directed_boundary(tris)[b_of].T  # in the order of pe[outer]: both sorted by (i < j)
    forward = ~reverse[c_of]
    start = np.where(forward, welded.index[c_of, a], welded.index[c_of, b])
    stop = np.where(forward, welded.index[c_of, b], welded.index[c_of, a])
    rim = np.stack([start, stop], axis=1)
    solid = thicken(welded.vertices, welded_normals(cell, state, welded, counts), faces, rim, thickness)

    E, B = len(edges), len(rim)
    upright_of = np.full(n0, -1, np.int64)
    upright_of[start] = np.arange(B)  # each boundary vertex starts one open edge
    top = n_inner + once  # the open edge's own id on the + sheet
    uprights = np.stack([start, start + n0], axis=1)
    diagonals = np.stack([start + n0, stop], axis=1)
    all_edges = np.concatenate([edges, edges + n0, uprights.astype(np.int32), diagonals.astype(np.int32)])
    up, diag = 2 * E + np.arange(B), 2 * E + B + np.arange(B)
    # rim triangles (b, a, a'), (b, a', b'): edges b->a, a->a', a'->b and b->a', a'->b', b'->b
    rim_edges = np.stack([np.stack([top, up, diag], axis=1),
                          np.stack([diag, top + E, 2 * E + upright_of[stop]], axis=1)], axis=1).reshape(-1, 3)
    all_corner_edges = np.concatenate([corner_edges, corner_edges[:, REVERSED] + np.int32(E),
                                       rim_edges.astype(np.int32)])
    return StructureMesh(solid.vertices.astype(np.float32), solid.faces.astype(np.int32, copy=False), all_edges,
                         all_corner_edges, solid.side, E, surface_vertices)


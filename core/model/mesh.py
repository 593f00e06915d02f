"""Array primitives of triangle meshes: one function per job, numpy arrays in and out.

Shapes: ``positions`` (n, 3) float64, ``triangles`` (t, 3) int, ``edges`` (e, 2) int with i < j.
Every other module of the engine uses these; none writes its own copy.
"""

from __future__ import annotations

import numpy as np


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3) row-wise cross products (np.cross's axis handling costs more than the product)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def dot_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m,) row-wise dot products of (m, 3) arrays, rounded the same whatever the arrays' memory
    layout (einsum's SIMD loops round differently with alignment; a resumed run must repeat the
    straight run bit for bit)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def triangle_cross(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(t, 3) cross products of the triangles' edges: twice the area times the unit normal."""
    # np.take gathers rows several times faster than fancy indexing
    p = np.take(positions, triangles, axis=0)
    p0 = p[:, 0]
    return cross_rows(p[:, 1] - p0, p[:, 2] - p0)


def triangle_areas(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(t,) triangle areas."""
    return 0.5 * np.linalg.norm(triangle_cross(positions, triangles), axis=1)


def total_area(positions: np.ndarray, triangles: np.ndarray) -> float:
    """The mesh's area."""
    return float(triangle_areas(positions, triangles).sum())


def vertex_normals(positions: np.ndarray, triangles: np.ndarray, cross: np.ndarray | None = None) -> np.ndarray:
    """(n, 3) area-weighted unit vertex normals (the direction of the area gradient of a flat star);
    ``cross``: the triangles' :func:`triangle_cross`, when it is at hand.  A vertex in no triangle
    gets a zero normal."""
    if cross is None:
        cross = triangle_cross(positions, triangles)
    n = len(positions)
    corners = triangles.T
    summed = np.empty((n, 3))
    for k in range(3):
        c = cross[:, k]
        summed[:, k] = (np.bincount(corners[0], c, minlength=n) + np.bincount(corners[1], c, minlength=n)
                        + np.bincount(corners[2], c, minlength=n))
    length = np.sqrt(np.einsum("ij,ij->i", summed, summed))
    length[length == 0] = 1.0
    return summed / length[:, None]


def sorted_order(key: np.ndarray, bound: int) -> tuple[np.ndarray, np.ndarray]:
    """(sorted keys, the stable order that sorts them) for (k,) non-negative integer keys below ``bound``.

    The keys and their indices are packed into one int64 and sorted with numpy's (vectorized)
    quicksort, about 8x faster than a stable argsort; ties keep the index order, as a stable sort.
    """
    key = key.astype(np.int64, copy=False)
    k = len(key)
    if bound * max(k, 1) < 2**62:
        packed = np.sort(key * k + np.arange(k, dtype=np.int64))
        sk = packed // max(k, 1)
        return sk, packed - sk * k
    order = np.argsort(key, kind="stable")
    return key[order], order


def unique_runs(key: np.ndarray, bound: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """np.unique(key, return_inverse=True) from one :func:`sorted_order`, with that order and where
    each unique key's run starts in it: (u,) unique keys, (k,) inverse, (k,) order, (u,) starts."""
    sk, order = sorted_order(key, bound)
    first = np.empty(len(sk), bool)
    first[:1] = True
    np.not_equal(sk[1:], sk[:-1], out=first[1:])
    start = np.flatnonzero(first)
    inverse = np.empty(len(sk), np.int64)
    inverse[order] = np.cumsum(first) - 1
    return sk[start], inverse, order, start


def edge_incidence(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """From one sort: (e, 2) unique undirected edges (i < j, sorted), (e,) how many triangles use
    each, and whether some directed edge is used twice (non-manifold, or orientations disagree)."""
    t = np.asarray(triangles, np.int64)
    a, b = t.ravel(), t[:, [1, 2, 0]].ravel()
    n = int(t.max(initial=0)) + 1
    # the undirected key with the direction as its lowest bit: equal neighbours after the sort are
    # a repeated directed edge, equal keys without that bit are the runs of one edge
    key = (np.minimum(a, b) * n + np.maximum(a, b)) * 2 + (a > b)
    key.sort()
    undirected = key >> 1
    first = np.ones(len(key), bool)
    first[1:] = undirected[1:] != undirected[:-1]
    start = np.flatnonzero(first)
    keys = undirected[start]
    counts = np.diff(np.append(start, len(key)))
    return np.stack([keys // n, keys % n], axis=1), counts, bool((key[1:] == key[:-1]).any())


def edges_of(triangles: np.ndarray) -> np.ndarray:
    """(e, 2) int32 unique undirected edges (i < j), sorted, of a triangle array."""
    return edge_incidence(triangles)[0].astype(np.int32)


def boundary_edge_triangles(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(b, 2) the boundary edges (i < j) of a triangle mesh, in sorted order, and (b,) the triangle
    each belongs to."""
    t = np.asarray(triangles, np.int64)
    a, b = t.ravel(), t[:, [1, 2, 0]].ravel()
    n = int(t.max(initial=0)) + 1
    keys, _, order, start = unique_runs(np.minimum(a, b) * n + np.maximum(a, b), n * n)
    once = np.diff(np.append(start, len(order))) == 1
    edge = keys[once]
    return np.stack([edge // n, edge % n], axis=1), order[start[once]] // 3


def edge_lengths(positions: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(e,) lengths of the edges (pairs of vertex indices)."""
    return np.linalg.norm(np.take(positions, edges[:, 1], axis=0) - np.take(positions, edges[:, 0], axis=0), axis=1)


def signed_areas_2d(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(t,) signed areas of triangles of (n, 2) points, positive counter-clockwise."""
    a, b, c = points[triangles[:, 0]], points[triangles[:, 1]], points[triangles[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def triangle_angles(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(t, 3) interior angles in degrees, angle k at corner k."""
    p = positions[triangles]
    angles = np.empty(triangles.shape)
    for k in range(3):
        e1 = p[:, (k + 1) % 3] - p[:, k]
        e2 = p[:, (k + 2) % 3] - p[:, k]
        cos = np.einsum("ij,ij->i", e1, e2) / (np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1))
        angles[:, k] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return angles


def closest_on_segment(points: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """(m, 3) closest points of the segment p0-p1 to (m, 3) points."""
    d = p1 - p0
    t = np.clip((points - p0) @ d / (d @ d), 0.0, 1.0)
    return p0 + t[:, None] * d


def lowest_bit(mask: np.ndarray) -> np.ndarray:
    """(m,) int32 index of the lowest set bit of each (non-zero) int64 mask."""
    return np.log2(mask & -mask).astype(np.int32)

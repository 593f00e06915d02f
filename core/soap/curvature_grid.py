"""Curvature-line grids: the solved patch rebuilt as a square grid in its curvature-line coordinates.

Why.  On a minimal surface the Hopf differential Q is holomorphic, and w = u + iv = integral of sqrt(Q)
is a conformal coordinate in which the lines of curvature are the u and v lines and the asymptotic
lines the diagonals; the metric is lambda^2 |dw|^2 with principal curvatures +-1/lambda^2.  A square
grid in w, each square cut along a diagonal, gives right isosceles triangles whose legs follow the
curvature lines and whose long side an asymptotic line, of size h ~ kappa^-1/2.  For a saddle with
principal curvatures +-kappa the linear interpolant's energy error (what a discrete minimal surface
pays in area) is kappa^2 |T|^2 / 6 per such triangle against 0.192 kappa^2 |T|^2 for an equilateral one
of the same area (13 % less), and h ~ kappa^-1/2 is the size field that minimises the error for a
triangle count (docs/benchmarks.md).

The map.  A mirror meets the surface along a planar geodesic, a line of curvature: a side on a
mirror is a u or v line.  A straight line of the surface is asymptotic: a diagonal.  A corner at a
flat point (a branch point of the Gauss map, order m) opens by (m + 2) / 2 in w.  So the solved part
maps onto a polygon of axis-parallel and diagonal sides, which the cell's data gives (``curvature_grid``
in its JSON, cells.md: corners in w and the element of each side), and w is the conformal map of the
patch onto that polygon with its corners matched.  That map minimises the Dirichlet energy among maps
that take each side onto its side (the energy is at least the polygon's area, with equality for a
conformal map), so it is one sparse linear solve: the cotangent Dirichlet energy of the grown net with
every boundary particle sliding on its side's line and the corners held.

The grid.  The polygon's corners lie on the lattice of spacing 1/n for n a multiple of the cell's
``divisor``; each square of the lattice inside the polygon gives two triangles, cut along a diagonal
side where one crosses it.  The grid's particles take their positions from the grown net (linear
interpolation in w) and their constraints from the side or corner they lie on; Newton then solves the
shape (its moves are normal, so the grid's tangential layout stays).
"""

from __future__ import annotations

import numpy as np

from ..model.cells import FREE
from ..model.errors import TopologyError
from ..model.estimate import MEAN_EDGE, particles_on
from ..model.mesh import total_area, triangle_cross
from ..model.state import Patch


def cotangent_stiffness(X: np.ndarray, T: np.ndarray):
    """(n, n) sparse CSR: the P1 stiffness (cotangent Laplacian) of the net ``X`` (n, 3), ``T`` (t, 3)."""
    import scipy.sparse as sp

    n = len(X)
    twice = np.linalg.norm(triangle_cross(X, T), axis=1)
    rows, cols, weights = [], [], []
    for k in range(3):
        i, j = T[:, (k + 1) % 3], T[:, (k + 2) % 3]
        u, v = X[i] - X[T[:, k]], X[j] - X[T[:, k]]
        half_cot = 0.5 * np.einsum("ij,ij->i", u, v) / np.maximum(twice, 1e-300)  # of the angle at corner k
        rows += [i, j, i, j]
        cols += [j, i, i, j]
        weights += [-half_cot, -half_cot, half_cot, half_cot]
    return sp.csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def conformal_coordinates(X: np.ndarray, T: np.ndarray, side: np.ndarray, corner: np.ndarray,
                          corners: np.ndarray) -> np.ndarray:
    """(n, 2): the net ``X`` (n, 3), ``T`` (t, 3) mapped conformally onto the polygon ``corners`` (m, 2).

    ``corner`` (n,) is the polygon corner a particle sits at (-1: none), ``side`` (n,) the side
    (corner i to corner i + 1) a particle slides on (-1: inside).  Minimises the cotangent Dirichlet
    energy of (u, v) with the corners held and every side particle on its side's line."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    n = len(X)
    base = np.zeros((n, 2))
    at_corner = corner >= 0
    base[at_corner] = corners[corner[at_corner]]
    # (u, v) = base + P z: a side particle has one unknown along its side, a free one two
    on_side = ~at_corner & (side >= 0)
    inside = ~at_corner & (side < 0)
    direction = np.roll(corners, -1, axis=0) - corners
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    s_idx, f_idx = np.flatnonzero(on_side), np.flatnonzero(inside)
    base[s_idx] = corners[side[s_idx]]
    unknowns = len(s_idx) + 2 * len(f_idx)
    col_s = np.arange(len(s_idx))
    col_f = len(s_idx) + 2 * np.arange(len(f_idx))
    rows = np.concatenate([2 * s_idx, 2 * s_idx + 1, 2 * f_idx, 2 * f_idx + 1])
    cols = np.concatenate([col_s, col_s, col_f, col_f + 1])
    vals = np.concatenate([direction[side[s_idx], 0], direction[side[s_idx], 1], np.ones(2 * len(f_idx))])
    P = sp.csr_matrix((vals, (rows, cols)), shape=(2 * n, unknowns))
    K = sp.kron(cotangent_stiffness(X, T), sp.identity(2), format="csr")  # (u0, v0, u1, v1, ...)
    q = base.ravel()
    z = spsolve((P.T @ K @ P).tocsc(), -(P.T @ (K @ q)))
    return (P @ z + q).reshape(n, 2)


def grid_net(corners: np.ndarray, divisions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The square grid of spacing 1/``divisions`` inside the convex polygon ``corners`` (m, 2), whose
    corners lie on it and whose sides are axis-parallel or diagonal: (points (k, 2), triangles (t, 3)
    counter-clockwise in the plane, side (k, m) bool: the sides each point lies on)."""
    n = divisions
    lattice = np.rint(corners * n).astype(np.int64)
    lo, hi = lattice.min(axis=0), lattice.max(axis=0)
    i, j = np.meshgrid(np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1]), indexing="ij")
    c00 = np.stack([i.ravel(), j.ravel()], 1)
    c10, c01, c11 = c00 + [1, 0], c00 + [0, 1], c00 + [1, 1]
    start, end = lattice, np.roll(lattice, -1, axis=0)
    d = end - start

    def offset(points):  # (k, m): the cross product of each side with the point (0: on its line)
        rel = points[:, None, :] - start[None]
        return d[None, :, 0] * rel[..., 1] - d[None, :, 1] * rel[..., 0]

    # a square whose rising diagonal lies on a side is cut along it; every other along the falling one
    rising = ((offset(c00) == 0) & (offset(c11) == 0)).any(axis=1)
    first = np.where(rising[:, None, None], np.stack([c00, c10, c11], 1), np.stack([c00, c10, c01], 1))
    second = np.where(rising[:, None, None], np.stack([c00, c11, c01], 1), np.stack([c10, c11, c01], 1))
    triangles = np.concatenate([first, second])
    orientation = np.sign(d[0, 0] * d[1, 1] - d[0, 1] * d[1, 0])  # the polygon's: +1 counter-clockwise
    # inside: the centroid strictly on the inner side of every side (3 x the centroid: integer, exact)
    rel = triangles.sum(axis=1)[:, None, :] - 3 * start[None]
    keep = ((orientation * (d[None, :, 0] * rel[..., 1] - d[None, :, 1] * rel[..., 0])) > 0).all(axis=1)
    triangles = triangles[keep]
    width = hi[1] - lo[1] + 1
    key = (triangles[..., 0] - lo[0]) * width + (triangles[..., 1] - lo[1])
    unique, inverse = np.unique(key.ravel(), return_inverse=True)
    points = np.stack([unique // width + lo[0], unique % width + lo[1]], 1)
    return points / n, inverse.reshape(-1, 3).astype(np.int32), offset(points) == 0


def locate(w: np.ndarray, T: np.ndarray, lattice: np.ndarray, divisions: int) -> tuple[np.ndarray, np.ndarray]:
    """For each lattice point ``lattice`` (k, 2) (integers: the point is lattice / divisions) the triangle
    of ``T`` (t, 3) it lies in, with the net mapped to ``w`` (n, 2), and its barycentric coordinates
    (k, 3): every triangle's bounding box is scanned for the lattice points in it (numpy only, without
    a search structure); a point on several triangles, or one just outside them all (rounding on the
    polygon's sides), takes the triangle it is deepest in.  TopologyError when a point is in none."""
    lo = lattice.min(axis=0)
    extent = lattice.max(axis=0) - lo + 1
    index = np.full(extent, -1, np.int64)
    index[lattice[:, 0] - lo[0], lattice[:, 1] - lo[1]] = np.arange(len(lattice))
    scaled = w[T] * divisions  # (t, 3, 2) in lattice units
    slack = 1e-9 * divisions
    first = np.maximum(np.ceil(scaled.min(axis=1) - slack).astype(np.int64), lo)
    last = np.minimum(np.floor(scaled.max(axis=1) + slack).astype(np.int64), lo + extent - 1)
    size = np.maximum(last - first + 1, 0)
    count = size[:, 0] * size[:, 1]
    tri = np.repeat(np.arange(len(T)), count)
    offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    ij = first[tri] + np.stack([offset // np.maximum(size[tri, 1], 1), offset % np.maximum(size[tri, 1], 1)], 1)
    point = index[ij[:, 0] - lo[0], ij[:, 1] - lo[1]]
    keep = point >= 0
    tri, ij, point = tri[keep], ij[keep], point[keep]
    a, b, c = scaled[tri, 0], scaled[tri, 1], scaled[tri, 2]
    e1, e2, r = b - a, c - a, ij - a
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (r[:, 0] * e2[:, 1] - r[:, 1] * e2[:, 0]) / det
        l2 = (e1[:, 0] * r[:, 1] - e1[:, 1] * r[:, 0]) / det
    bary = np.stack([1 - l1 - l2, l1, l2], 1)
    depth = np.where(det != 0, bary.min(axis=1), -np.inf)
    # per point the candidate it is deepest in: sort by (point, depth) and take each point's last
    order = np.lexsort((depth, point))
    last_of = np.flatnonzero(np.append(point[order][1:] != point[order][:-1], True))
    best = order[last_of]
    found = np.full(len(lattice), -1, np.int64)
    found[point[best]] = best
    if (found < 0).any() or (depth[found] < -1e-6).any():  # the map missed part of the polygon
        raise TopologyError("the curvature-line map of the net does not cover its polygon")
    return tri[found], bary[found]


def divisions_for(corners: np.ndarray, divisor: int, particles: float) -> int:
    """The grid's divisions (a multiple of ``divisor``) that give about ``particles`` lattice points."""
    x, y = corners[:, 0], corners[:, 1]
    area = 0.5 * abs(x @ np.roll(y, -1) - y @ np.roll(x, -1))
    return max(divisor, divisor * int(round(np.sqrt(particles / area) / divisor)))


def rebuild_as_grid(patch: Patch, geo, counts: dict, L: float) -> Patch:
    """A level's remeshing step: the converged ``patch`` rebuilt as the curvature-line grid with about the
    particles a remeshed net at the ideal length ``L`` would have (estimate.py's density), so the cap
    estimated before the growth holds; ``counts`` gets the grid's divisions."""
    particles = particles_on(total_area(patch.positions, patch.triangles), MEAN_EDGE["soap"] * L)
    grid = geo.curvature_grid
    divisions = divisions_for(grid.corners, grid.divisor, particles)
    counts["grid_divisions"] = divisions
    return grid_patch(patch, geo, divisions)


def grid_patch(patch: Patch, geo, divisions: int) -> Patch:
    """The solved patch rebuilt as the curvature-line grid of ``divisions`` (geo.curvature_grid: the
    cell's polygon); positions from ``patch`` (a converged net) by linear interpolation in w, the
    corners' particles as they were, the sides' particles on their sides' elements."""
    grid = geo.curvature_grid
    X, T, mask = patch.positions, patch.triangles, patch.mask
    m = len(grid.corners)
    on = (mask[:, None] & grid.side_bits[None, :]) != 0  # (n, m)
    at = on & np.roll(on, 1, axis=1)  # corner i: on side i - 1 and side i
    corner = np.where(at.any(axis=1), at.argmax(axis=1), -1)
    side = np.where(on.sum(axis=1) == 1, on.argmax(axis=1), -1)
    old_corner = np.array([np.flatnonzero(corner == i)[0] for i in range(m)])
    w = conformal_coordinates(X, T, side, corner, grid.corners)

    points, triangles, sides = grid_net(grid.corners, divisions)
    # the grown net's orientation in w decides the grid's
    a, b = w[T[:, 1]] - w[T[:, 0]], w[T[:, 2]] - w[T[:, 0]]
    if (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum() < 0:
        triangles = triangles[:, [0, 2, 1]]
    triangle, bary = locate(w, T, np.rint(points * divisions).astype(np.int64), divisions)
    positions = np.einsum("ki,kij->kj", bary, X[T[triangle]])

    k = len(points)
    kind = np.full(k, FREE, np.int8)
    cid = np.full(k, -1, np.int32)
    new_mask = np.zeros(k, mask.dtype)
    count = sides.sum(axis=1)
    for i in range(m):
        # a side's particles lie on what both its corners lie on (as a split of a constrained edge)
        along = (count == 1) & sides[:, i]
        new_mask[along] = mask[old_corner[i]] & mask[old_corner[(i + 1) % m]]
        corner_point = (count >= 2) & sides[:, i] & sides[:, i - 1]
        c = old_corner[i]
        positions[corner_point] = X[c]
        kind[corner_point], cid[corner_point], new_mask[corner_point] = patch.kind[c], patch.constraint[c], mask[c]
    along = (count == 1)
    kind[along], cid[along] = geo.constraint_of_mask(new_mask[along])
    positions = geo.project(positions, kind, cid)
    return Patch(positions, triangles, kind, cid, new_mask)

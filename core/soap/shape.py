"""The shape of a soap film: the area, its constrained gradient and Newton steps on it.

Each particle has at most one *shape* degree of freedom, the direction in which its constraint lets
it change the surface (the other directions only slide it along the surface, which the spacing
takes care of):

- free: along its vertex normal;
- on a mirror (a face): the vertex normal projected into the mirror, so it stays on the mirror;
- on a segment the surface crosses (P's OE and FV): along the segment;
- on a straight line of the surface (P's b-c, D's A-B and B-C) and fixed: none.

With one scalar per particle the area Hessian is a sparse SPD matrix of the size of the particle
count (not three times it), assembled exactly from per-triangle 3x3 blocks.  Its structure is built
once per topology and refilled with ``bincount``; SuperLU factors it in its symmetric mode
(``diag_pivot_thresh=0``: with partial pivoting it is about 160x slower), ordered by minimum degree on
A + A^T below DISSECTION_FROM dofs and from there by a geometric nested dissection of the particles
being factored at (ordering.py: taken from the positions, so a resumed run that refactors at the
stored positions orders as the straight run did).  Measured on the batwing's final Hessians: 0.155 s
with the ordering against COLAMD's 0.224 s and MMD's 0.356 s at 37 488 dofs, 26 against MMD's 31 ms at
9 516; the solutions agree to 1e-12 (docs/benchmarks.md).
The normal directions change with the shape, so the Newton step is in a moving frame; it still
converges quadratically in practice because the tangential part of the gradient is second order.
"""

from __future__ import annotations

import numpy as np

from ..model.cells import FACE, FREE, SEGMENT, Cell
from ..model.mesh import cross_rows, dot_rows, lowest_bit, total_area, triangle_cross, unique_runs, vertex_normals
from ..model.state import same_array
from .ordering import nested_dissection


class ElementGeometry:
    """What the shape and remeshing code needs of a cell, scaled to a cube edge ``size``.

    Particles carry one combined bit mask of the elements they lie on: bit ``f`` for face ``f``,
    bit ``face_count + s`` for segment ``s`` (``on_faces | on_segments << face_count``).
    """

    def __init__(self, cell: Cell, constraints):
        self.constraints = constraints
        self.face_count = cell.face_count
        self.segment_count = len(cell.segment_names)
        self.face_normals = cell.face_normals
        ends = cell.segment_ends
        d = ends[:, 1] - ends[:, 0]
        self.segment_dirs = d / np.linalg.norm(d, axis=1)[:, None]
        self.surface_line = np.array([(cell.surface_lines >> s) & 1 == 1 for s in range(self.segment_count)], bool)
        self.segment_bits = ((1 << self.segment_count) - 1) << self.face_count
        self.face_bits = (1 << self.face_count) - 1
        self.mirror_bits = cell.mirror_bits
        self.curvature_grid = cell.curvature_grid  # the solved part in curvature-line coordinates (or None)

    def combined_mask(self, on_faces: np.ndarray, on_segments: np.ndarray) -> np.ndarray:
        return on_faces | (on_segments << self.face_count)

    def split_mask(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return mask & self.face_bits, mask >> self.face_count

    def constraint_of_mask(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Kind and constraint of new particles lying on the elements of ``mask`` (a segment wins)."""
        kind = np.full(len(mask), FREE, np.int8)
        cid = np.full(len(mask), -1, np.int32)
        for f in range(self.face_count):
            sel = (mask >> f) & 1 == 1
            kind[sel], cid[sel] = FACE, f
        for s in range(self.segment_count):
            sel = (mask >> (self.face_count + s)) & 1 == 1
            kind[sel], cid[sel] = SEGMENT, s
        return kind, cid

    def project(self, positions: np.ndarray, kind: np.ndarray, cid: np.ndarray) -> np.ndarray:
        """Every particle exactly on its constraint (:meth:`CellConstraints.project_arrays`)."""
        return self.constraints.project_arrays(positions, kind, cid)

    def directions(self, normals: np.ndarray, kind: np.ndarray, cid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per particle the unit shape direction ``d`` (0 where none) and, for particles that move in
        one dimension, the unit sliding direction ``t`` (0 for free and fixed particles)."""
        d = normals.copy()
        t = np.zeros_like(normals)
        face = kind == FACE
        if face.any():
            fn = self.face_normals[cid[face]]
            q = normals[face] - np.einsum("ij,ij->i", normals[face], fn)[:, None] * fn
            q /= np.linalg.norm(q, axis=1)[:, None]
            d[face] = q
            t[face] = cross_rows(fn, q)  # along the boundary curve in the mirror
        seg = kind == SEGMENT
        if seg.any():
            u = self.segment_dirs[cid[seg]]
            inside = self.surface_line[cid[seg]][:, None]
            d[seg] = np.where(inside, 0.0, u)
            t[seg] = np.where(inside, u, 0.0)
        d[~self.has_shape_dof(kind, cid)] = 0.0
        return d, t

    def has_shape_dof(self, kind: np.ndarray, cid: np.ndarray) -> np.ndarray:
        has = (kind == FREE) | (kind == FACE)
        seg = kind == SEGMENT
        has[seg] = ~self.surface_line[cid[seg]]
        return has


def _triangle_terms(positions, triangles, d):
    """Per triangle: unit normal, twice the area, and w_k = d_k x (p_{k+1} - p_{k+2})."""
    p = np.take(positions, triangles, axis=0)
    dd = np.take(d, triangles, axis=0)
    p0, p1, p2 = p[:, 0], p[:, 1], p[:, 2]
    u = cross_rows(p1 - p0, p2 - p0)
    twice = np.sqrt(dot_rows(u, u))
    n = u / twice[:, None]
    w = cross_rows(dd, np.stack([p1 - p2, p2 - p0, p0 - p1], axis=1))  # p_{k+1} - p_{k+2}
    nw = np.einsum("fkj,fj->fk", w, n)  # twice the area's derivative along d_k
    return n, twice, w, nw, dd


def area_gradient(geometry: ElementGeometry, positions, triangles, kind, cid):
    """(area, the area's derivative along each particle's shape direction (0 where none), the
    directions, the vertex normals, the triangle terms of :func:`_triangle_terms`)."""
    normals = vertex_normals(positions, triangles)
    d, _ = geometry.directions(normals, kind, cid)
    terms = _triangle_terms(positions, triangles, d)
    _, twice, _, nw, _ = terms
    g = np.bincount(triangles.ravel(), 0.5 * nw.ravel(), minlength=len(positions))
    return 0.5 * float(twice.sum()), g, d, normals, terms


def shape_gradient(geometry: ElementGeometry, positions, triangles, kind, cid):
    """:func:`area_gradient`'s area, derivatives, directions and normals, the per-particle
    barycentric area, and which particles have a shape direction."""
    area, g, d, normals, (_, twice, _, _, _) = area_gradient(geometry, positions, triangles, kind, cid)
    bary = np.bincount(triangles.ravel(), np.repeat(twice / 6.0, 3), minlength=len(positions))
    return area, g, d, normals, bary, geometry.has_shape_dof(kind, cid)


# dofs up to which a Hessian whose factorization pivoted has its inertia counted from its eigenvalues
# (a coarse net of a few hundred particles; a dense eigensolver takes seconds at this size)
DENSE_INERTIA_LIMIT = 3_000
DISSECTION_FROM = 8_000  # dofs: the factorization's ordering changes from MMD_AT_PLUS_A to nested dissection


class AreaNewton:
    """Newton on the area in the particles' shape directions, for one topology."""

    def __init__(self, geometry: ElementGeometry, triangles: np.ndarray, kind: np.ndarray, cid: np.ndarray,
                 mean_edge: float):
        self.geometry, self.triangles, self.kind, self.cid = geometry, triangles, kind, cid
        n = len(kind)
        has = geometry.has_shape_dof(kind, cid)
        self.dof = np.full(n, -1, np.int64)
        self.dof[has] = np.arange(int(has.sum()))
        self.m = int(has.sum())
        self.moving = np.flatnonzero(has)
        D = self.dof[triangles]
        rows = np.repeat(D, 3, axis=1).ravel()
        cols = np.tile(D, (1, 3)).ravel()
        self.valid = (rows >= 0) & (cols >= 0)
        width = max(self.m, 1)
        keys, self.inverse, _, _ = unique_runs(rows[self.valid] * width + cols[self.valid], width**2)
        r, c = keys // width, keys % width
        # sorted by (row, col): as CSR of a symmetric matrix it is also its CSC
        self.indices = c.astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=self.m))]).astype(np.int32)
        self.nnz = len(keys)
        self.mean_edge = float(mean_edge)
        self.lu = None
        self.order = None  # the dissection's order of the dofs in the last factorization (None: MMD's own)
        self._ordered_at = None  # the positions it was taken at
        self._dof_edges = None

    def gradient(self, positions: np.ndarray):
        """(area, gradient per dof, directions, the triangle terms the Hessian is made of)."""
        area, g, d, _, terms = area_gradient(self.geometry, positions, self.triangles, self.kind, self.cid)
        return area, g[self.moving], d, terms

    def hessian(self, terms) -> np.ndarray:
        """The Hessian's values (in the structure's order) from :meth:`gradient`'s triangle terms."""
        n, twice, w, nw, dd = terms
        # second derivative of |u|/2 with u linear in each displacement: (W W^T - (nW)(nW)^T)/(2|u|)
        # plus the bilinear term of u in two displacements (d_k x d_{k+1} . n / 2)
        h = np.matmul(w, w.transpose(0, 2, 1)) - nw[:, :, None] * nw[:, None, :]
        h *= (0.5 / twice)[:, None, None]
        q = 0.5 * np.einsum("fkj,fj->fk", cross_rows(dd, dd[:, [1, 2, 0]]), n)
        for k in range(3):
            a, b = k, (k + 1) % 3
            h[:, a, b] += q[:, k]
            h[:, b, a] += q[:, k]
        return np.bincount(self.inverse, h.ravel()[self.valid], minlength=self.nnz)

    def factor(self, values: np.ndarray, positions: np.ndarray, shift: float = 0.0) -> None:
        """Factor the Hessian ``values`` taken at ``positions`` (n, 3) (their dissection orders it)."""
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        matrix = sp.csc_matrix((values, self.indices, self.indptr), shape=(self.m, self.m))
        if shift:
            matrix = matrix + shift * sp.identity(self.m, format="csc")
        self.order = None
        if self.m >= DISSECTION_FROM:
            if not same_array(self._ordered_at, positions):
                self._order, self._ordered_at = nested_dissection(positions[self.moving], self.dof_edges()), positions
            self.order = self._order
            matrix = matrix[self.order][:, self.order]
        self.lu = splu(matrix, permc_spec="MMD_AT_PLUS_A" if self.order is None else "NATURAL",
                       diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))

    def dof_edges(self) -> np.ndarray:
        """(k, 2): the pairs of dofs the Hessian couples (its structure's upper triangle), once per topology."""
        if self._dof_edges is None:
            rows = np.repeat(np.arange(self.m), np.diff(self.indptr))
            upper = rows < self.indices
            self._dof_edges = np.stack([rows[upper], self.indices[upper]], 1)
        return self._dof_edges

    def negative_eigenvalues(self, values: np.ndarray, positions: np.ndarray) -> int:
        """The Hessian's index (its number of negative eigenvalues), by Sylvester's law from the
        signs of its LDL^T pivots: the symmetric-mode factorization without pivoting permutes rows
        and columns alike, so U's diagonal is D."""
        if self.m == 0:
            return 0
        self.factor(values, positions)
        if np.array_equal(self.lu.perm_r, self.lu.perm_c):
            return int((self.lu.U.diagonal() < 0).sum())
        # a pivot was swapped (a nearly singular leading block, as on a coarse net): no inertia from U's
        # diagonal, so count the eigenvalues where a dense solve is affordable
        if self.m > DENSE_INERTIA_LIMIT:
            raise ArithmeticError("the factorization pivoted; its diagonal does not give the inertia")
        import scipy.sparse as sp

        matrix = sp.csc_matrix((values, self.indices, self.indptr), shape=(self.m, self.m)).toarray()
        return int((np.linalg.eigvalsh(matrix) < 0).sum())

    def solve(self, g: np.ndarray) -> np.ndarray:
        """The Newton step -H^-1 g of the last factorization."""
        if self.order is None:
            return self.lu.solve(-g)
        step = np.empty_like(g)
        step[self.order] = self.lu.solve(-g[self.order])
        return step

    def moved(self, positions: np.ndarray, d: np.ndarray, delta: np.ndarray) -> np.ndarray:
        out = positions.copy()
        out[self.moving] += delta[self.dof[self.moving]][:, None] * np.take(d, self.moving, axis=0)
        return self.geometry.project(out, self.kind, self.cid)


def newton_step(newton: AreaNewton, positions: np.ndarray, area: float, g: np.ndarray, d: np.ndarray,
                values: np.ndarray | None, max_step: float = 1.0 / 3.0, descent: bool = True):
    """One Newton step at ``positions`` from :meth:`AreaNewton.gradient`'s ``area``, ``g`` and ``d``; returns (new positions, largest move).

    ``values`` (the Hessian) refactors; None reuses the last factorization.  The step is capped at
    ``max_step`` times the mean edge (a trust region).  With ``descent`` (a minimum is sought), a step
    that is not a descent direction (an indefinite Hessian far from the solution) is retried with a
    diagonal shift, and the step is halved while it raises the area; without it (a saddle: any
    critical point of the area), the Hessian is taken as it is and the full capped step is taken.
    """
    if newton.m == 0:
        return positions, 0.0
    if values is not None:
        newton.factor(values, positions)
    delta = newton.solve(g)
    if descent and g @ delta >= 0 and values is not None:
        scale = float(np.abs(values).max())
        shift = 1e-3 * scale
        while g @ delta >= 0 and shift < 1e3 * scale:
            newton.factor(values, positions, shift)
            delta = newton.solve(g)
            shift *= 10
    cap = max_step * newton.mean_edge
    biggest = float(np.abs(delta).max())
    if biggest > cap:
        delta *= cap / biggest
    step = 1.0
    new = newton.moved(positions, d, delta)
    new_area = total_area(new, newton.triangles) if descent else area
    while descent and new_area > area * (1 + 1e-13) and step > 1e-3:
        step *= 0.5
        new = newton.moved(positions, d, step * delta)
        new_area = total_area(new, newton.triangles)
    return new, step * float(np.abs(delta).max())


def mirror_angles_deg(geometry: ElementGeometry, positions, triangles, boundary_edges, boundary_triangle,
                      mask) -> np.ndarray:
    """Per boundary edge on a mirror, the deviation from 90 deg of the angle between its triangle's
    normal and the mirror's normal (empty when there is none)."""
    common = mask[boundary_edges[:, 0]] & mask[boundary_edges[:, 1]] & geometry.mirror_bits
    sel = np.flatnonzero(common)
    if len(sel) == 0:
        return np.empty(0)
    u = triangle_cross(positions, triangles[boundary_triangle[sel]])
    u /= np.linalg.norm(u, axis=1)[:, None]
    face = lowest_bit(common[sel])
    cos = np.abs(np.einsum("ij,ij->i", u, geometry.face_normals[face]))
    return np.degrees(np.arcsin(np.minimum(1.0, cos)))

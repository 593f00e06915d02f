"""Exact, bounded constraint projections.

A face particle is projected onto its face plane and then clamped to the face *polygon*; an edge
(segment) particle onto its segment; a free particle is clamped into the cell; a fixed particle
never moves.  A face particle that reaches an edge of its polygon stays a face particle, clamped
to the polygon: only the growth turns particles into edge particles.
"""

from __future__ import annotations

import numpy as np

from .cells import FACE, FIXED, FREE, SEGMENT, Cell
from .mesh import closest_on_segment, dot_rows
from .state import NetState, same_array


class FacePolygon:
    """A convex planar polygon (counter-clockwise about its outward normal): closest points on it."""

    def __init__(self, polygon: np.ndarray, normal: np.ndarray, offset: float):
        self.polygon = polygon
        self.normal = normal
        self.offset = float(offset)
        edges = np.roll(polygon, -1, axis=0) - polygon
        self.edge_normals = np.cross(normal, edges)  # in-plane, pointing into the polygon
        self.edge_offsets = np.einsum("kj,kj->k", self.edge_normals, polygon)

    def closest(self, points: np.ndarray) -> np.ndarray:
        q = points - (points @ self.normal - self.offset)[:, None] * self.normal
        outside = np.flatnonzero((q @ self.edge_normals.T < self.edge_offsets).any(axis=1))
        if len(outside):
            qo = q[outside]
            best = np.full(len(outside), np.inf)
            k = len(self.polygon)
            for e in range(k):
                c = closest_on_segment(qo, self.polygon[e], self.polygon[(e + 1) % k])
                dist = np.einsum("ij,ij->i", c - qo, c - qo)
                closer = dist < best
                best[closer] = dist[closer]
                q[outside[closer]] = c[closer]
        return q


class CellConstraints:
    """The cell's faces, segments and interior scaled to a cube edge ``size``."""

    def __init__(self, cell: Cell, size: float):
        self.cell = cell
        self.size = float(size)
        self.normals = cell.face_normals
        self.offsets = cell.face_offsets * size
        self.faces = [FacePolygon(p * size, n, d) for p, n, d in zip(cell.face_polygons, self.normals, self.offsets)]
        self.segments = cell.segment_ends * size
        self._plan = None  # project_arrays' gathers for the constraint arrays it was last given

    def clamp_into_cell(self, points: np.ndarray) -> np.ndarray:
        """Points outside the convex cell are moved to the closest point of its boundary."""
        outside = np.flatnonzero((points @ self.normals.T > self.offsets).any(axis=1))
        if len(outside) == 0:
            return points
        po = points[outside]
        best = np.full(len(outside), np.inf)
        result = po.copy()
        for face in self.faces:
            c = face.closest(po)
            dist = np.einsum("ij,ij->i", c - po, c - po)
            closer = dist < best
            best[closer] = dist[closer]
            result[closer] = c[closer]
        points = points.copy()
        points[outside] = result
        return points

    def project(self, state: NetState, proposed: np.ndarray) -> np.ndarray:
        """Proposed positions made to satisfy every particle's constraint exactly, fixed particles
        kept where the state has them (the thesis mode's projection, group by group: it agrees with
        :meth:`project_arrays` to rounding, 6e-14 a, and keeps the thesis runs' bits).
        """
        out = proposed.copy()
        for (kind, cid), idx in state.constraint_groups().items():
            if len(idx) == 0:
                continue
            if kind == FACE:
                out[idx] = self.faces[cid].closest(proposed[idx])
            elif kind == SEGMENT:
                out[idx] = closest_on_segment(proposed[idx], *self.segments[cid])
            elif kind == FREE:
                out[idx] = self.clamp_into_cell(proposed[idx])
            elif kind == FIXED:
                out[idx] = state.positions[idx]
        return out

    def project_arrays(self, positions: np.ndarray, kind: np.ndarray, cid: np.ndarray) -> np.ndarray:
        """(n, 3) positions with every particle exactly on its constraint, for (n,) kinds and constraint
        ids (fixed particles stay where the positions put them).

        Vectorized over all particles of a kind: the plane and segment projections at once, the
        polygon and cell clamps only for the few particles outside them (the soap mode's projection).
        """
        # the same (read-only) constraint arrays come back many times between topology edits
        if self._plan is None or not (same_array(self._plan[0], kind) and same_array(self._plan[1], cid)):
            self._plan = (kind, cid, self._projection_plan(kind, cid))
        face, fn, fo, en, eo, fcid, seg, p0, d, inv, free = self._plan[2]
        out = positions.copy()
        if len(face):
            q = np.take(positions, face, axis=0)
            q -= (dot_rows(q, fn) - fo)[:, None] * fn
            inside = en[:, :, 0] * q[:, 0, None] + en[:, :, 1] * q[:, 1, None] + en[:, :, 2] * q[:, 2, None]
            outside = np.flatnonzero((inside < eo).any(axis=1))
            for f in np.unique(fcid[outside]):  # clamped to the polygon: rare
                sel = outside[fcid[outside] == f]
                q[sel] = self.faces[f].closest(q[sel])
            out[face] = q
        if len(seg):
            t = np.clip(dot_rows(np.take(positions, seg, axis=0) - p0, d) * inv, 0.0, 1.0)
            out[seg] = p0 + t[:, None] * d
        if len(free):
            pf = np.take(positions, free, axis=0)
            outside = np.flatnonzero((pf @ self.normals.T > self.offsets).any(axis=1))
            if len(outside):
                out[free[outside]] = self.clamp_into_cell(pf[outside])
        return out

    def _projection_plan(self, kind: np.ndarray, cid: np.ndarray):
        c = self
        face = np.flatnonzero(kind == FACE)
        fcid = cid[face].astype(np.int64)
        fn = c.normals[fcid]
        fo = c.offsets[fcid]
        k = max(len(poly.polygon) for poly in c.faces)
        # per face its polygon's inward edge normals, padded with never-violated rows
        en_face = np.zeros((len(c.faces), k, 3))
        eo_face = np.full((len(c.faces), k), -np.inf)
        for f, poly in enumerate(c.faces):
            en_face[f, :len(poly.polygon)] = poly.edge_normals
            eo_face[f, :len(poly.polygon)] = poly.edge_offsets
        seg = np.flatnonzero(kind == SEGMENT)
        ends = c.segments[cid[seg].astype(np.int64)]
        p0 = ends[:, 0]
        d = ends[:, 1] - ends[:, 0]
        inv = 1.0 / dot_rows(d, d)
        free = np.flatnonzero(kind == FREE)
        return face, fn, fo, en_face[fcid], eo_face[fcid], fcid, seg, p0, d, inv, free

    def residuals(self, state: NetState) -> np.ndarray:
        """Per particle, the distance to its constraint set (0 for fixed), in scene units."""
        return np.linalg.norm(self.project(state, state.positions) - state.positions, axis=1)

"""Exact, bounded constraint projections.

A face particle is projected onto its face plane and then clamped to the face *polygon*; an edge
(segment) particle onto its segment; a free particle is clamped into the cell; a fixed particle
never moves.  A face particle that reaches an edge of its polygon stays a face particle, clamped
to the polygon: only the growth turns particles into edge particles.
"""

from __future__ import annotations

import numpy as np

from .cells import FACE, FIXED, FREE, SEGMENT, Cell
from .mesh import closest_on_segment
from .state import NetState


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
        """Proposed positions made to satisfy every particle's constraint exactly."""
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

    def residuals(self, state: NetState) -> np.ndarray:
        """Per particle, the distance to its constraint set (0 for fixed), in scene units."""
        return np.linalg.norm(self.project(state, state.positions) - state.positions, axis=1)

"""Figures of a patch (seed text section 4), measured on the state alone."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cells import Cell
from .constraints import CellConstraints
from .mesh import boundary_edge_triangles, edge_incidence, triangle_areas
from .state import NetState
from .topology import boundary_spring_mask, spring_lengths


def valence_histogram(state: NetState) -> dict[int, int]:
    valence = np.bincount(state.springs.ravel(), minlength=state.particle_count)
    values, counts = np.unique(valence, return_counts=True)
    return {int(v): int(c) for v, c in zip(values, counts)}


def thesis_radius_deviation(cell: Cell, state: NetState, size: float) -> float | None:
    """The thesis's curvature check (section 4.1), measured against a circle as the thesis did.

    The largest relative distance ``|r - R| / R`` of the patch's boundary particles on the cube
    face (``cell.neck``) from the circle of radius ``R`` about the face centre.  The neck of the
    exact P surface is not a circle: it scores 0.954 % here (radius a/4 towards the edge
    midpoints, 0.2476157 a along the diagonals).
    """
    if cell.neck is None:
        return None
    face = cell.face_index(cell.neck["face"])
    on_face = (state.on_faces & (1 << face)) != 0
    centre = np.asarray(cell.neck["center"], float) * size
    radius = cell.neck["radius"] * size
    r = np.linalg.norm(state.positions[on_face] - centre, axis=1)
    return float(np.max(np.abs(r - radius)) / radius)


def shape_metrics(cell: Cell, constraints: CellConstraints, state: NetState) -> dict:
    """How minimal the patch is and how it meets its boundary, in units of the cube edge a.

    - ``mean_curvature_rms_a`` / ``_max_a``: |H| a over the particles with a shape direction, with
      H = (area gradient along the direction) / (2 * barycentric area * (vertex normal . direction)),
      the discrete mean curvature (Pinkall-Polthier); 0 on the exact discrete minimal surface.
    - ``boundary_distance_max_a``: the largest distance of a face particle from its plane or a
      segment particle from its line.
    - ``mirror_angle_max_deg``: the largest deviation from 90 deg of the angle between a boundary
      triangle's normal and its mirror's normal.
    - ``d_t`` (with ``d_t_error``) and ``half_turn_residual`` from the cell's ``corner_check``.
    """
    from .cells import FACE, SEGMENT
    from .shape import ElementGeometry, mirror_angles_deg, shape_gradient

    size = constraints.size
    geo = ElementGeometry(cell, constraints)
    X, T = state.positions, state.triangles
    _, g, d, normals, bary, has = shape_gradient(geo, X, T, state.kind, state.constraint)
    cos = np.abs(np.einsum("ij,ij->i", normals, d))
    h = np.abs(g[has]) / (2.0 * bary[has] * np.maximum(cos[has], 1e-12)) * size
    distance = np.zeros(state.particle_count)
    face = state.kind == FACE
    if face.any():
        c = state.constraint[face]
        distance[face] = np.abs(np.einsum("ij,ij->i", X[face], cell.face_normals[c]) - constraints.offsets[c])
    seg = state.kind == SEGMENT
    if seg.any():
        ends = constraints.segments[state.constraint[seg]]
        u = ends[:, 1] - ends[:, 0]
        u /= np.linalg.norm(u, axis=1)[:, None]
        v = X[seg] - ends[:, 0]
        distance[seg] = np.linalg.norm(v - np.einsum("ij,ij->i", v, u)[:, None] * u, axis=1)
    edges, owner = boundary_edge_triangles(T)
    mask = geo.combined_mask(state.on_faces, state.on_segments)
    angles = mirror_angles_deg(geo, X, T, edges, owner, mask)
    out = {
        "mean_curvature_rms_a": float(np.sqrt(np.mean(h**2))) if len(h) else 0.0,
        "mean_curvature_max_a": float(h.max()) if len(h) else 0.0,
        "boundary_distance_max_a": float(distance.max() / size),
        "mirror_angle_max_deg": float(angles.max()) if len(angles) else 0.0,
    }
    check = cell.corner_check
    if check:
        on = np.flatnonzero(seg & (state.constraint == cell.segment_index(check["segment"])))
        if len(on) == 1:
            p0, p1 = constraints.segments[cell.segment_index(check["segment"])]
            t = float((X[on[0]] - p0) @ (p1 - p0) / ((p1 - p0) @ (p1 - p0)))
            out.update(d_t=t, d_t_error=t - check["exact_t"])
        pair = check.get("half_turn_pair")
        if pair:
            ends = [np.flatnonzero(seg & (state.constraint == cell.segment_index(name))) for name in pair["segments"]]
            if all(len(e) == 1 for e in ends):
                axis = pair["axis"]
                total = X[ends[0][0], axis] + X[ends[1][0], axis]
                out["half_turn_residual"] = float(abs(total - pair["sum"] * size) / size)
    return out


def patch_metrics(cell: Cell, constraints: CellConstraints, state: NetState, ideal_length: float) -> dict:
    """The figures of :func:`history_metrics` and those a history row does not keep."""
    size = constraints.size
    out = history_metrics(cell, constraints, state, ideal_length)
    area = out["patch_area"]
    out.update({
        "boundary_springs": int(boundary_spring_mask(state).sum()),
        "module_triangles": cell.group_order * len(state.triangles),
        "valence_histogram": valence_histogram(state),
        "module_area": cell.group_order * area,
        "area_per_unit_cell": cell.copies_per_unit_cell * area / size**2,
        "constraint_residual_max_a": float(constraints.residuals(state).max() / size),
    })
    return out


def history_metrics(cell: Cell, constraints: CellConstraints, state: NetState, ideal_length: float) -> dict:
    """The figures of a history row (simulation.HISTORY_COLUMNS), which :func:`patch_metrics`
    completes (it is logged at every level, so it leaves out what a row does not keep)."""
    size = constraints.size
    lengths = spring_lengths(state)
    deviation = np.abs(lengths - state.rest_lengths) / state.rest_lengths
    area = float(triangle_areas(state.positions, state.triangles).sum())
    per_cell = cell.copies_per_unit_cell * area / size**2
    return {
        "particles": state.particle_count,
        "springs": state.spring_count,
        "triangles": len(state.triangles),
        "ideal_length": float(ideal_length),
        "mean_length_deviation": float(deviation.mean()),
        "length_deviation_spread": float(deviation.std()),
        "length_cv": float(lengths.std() / lengths.mean()),
        "mean_length": float(lengths.mean()),
        "patch_area": area,
        "area_error": per_cell / cell.reference_area - 1.0,
        "thesis_radius_deviation": thesis_radius_deviation(cell, state, size),
    }


@dataclass(frozen=True)
class MeshTopology:
    euler_characteristic: int
    boundary_loops: list  # loops of vertex indices
    manifold: bool


def mesh_topology(vertex_count: int, faces: np.ndarray) -> MeshTopology:
    """Euler characteristic, boundary loops and manifoldness, from one pass over the edges."""
    edges, counts, repeated = edge_incidence(faces)
    return MeshTopology(int(vertex_count - len(edges) + len(faces)), _loops(edges[counts == 1]),
                        _manifold(vertex_count, faces, edges, counts, repeated))


def _loops(boundary: np.ndarray) -> list[np.ndarray]:
    nxt: dict[int, list[int]] = {}
    for a, b in boundary.tolist():
        nxt.setdefault(a, []).append(b)
        nxt.setdefault(b, []).append(a)
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        loop, prev, cur = [start], -1, start
        seen.add(start)
        while True:
            options = [v for v in nxt[cur] if v != prev]
            if not options or options[0] == start:
                break
            prev, cur = cur, options[0]
            if cur in seen:
                break
            seen.add(cur)
            loop.append(cur)
        loops.append(np.array(loop))
    return loops


def _manifold(vertex_count: int, faces: np.ndarray, edges: np.ndarray, counts: np.ndarray, repeated: bool) -> bool:
    if repeated or (counts > 2).any():
        return False
    incident = np.bincount(faces.ravel(), minlength=vertex_count)
    inner_edges = np.bincount(edges[counts == 2].ravel(), minlength=vertex_count)
    boundary_degree = np.bincount(edges[counts == 1].ravel(), minlength=vertex_count)
    fans = incident - inner_edges  # 0 around an interior vertex, 1 per fan at a boundary vertex
    interior = boundary_degree == 0
    return bool((incident > 0).all() and (fans[interior] == 0).all()
                and (fans[~interior] == 1).all() and (boundary_degree[~interior] == 2).all())

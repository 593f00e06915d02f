"""Figures of a patch (seed text section 4), measured on the state alone."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.cells import Cell
from ..model.constraints import CellConstraints
from ..model.mesh import boundary_edge_triangles, edge_incidence, triangle_areas
from ..model.state import NetState
from ..model.disk import boundary_spring_mask, spring_lengths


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
    - ``corners_a``: per cell edge holding one particle (a corner of the patch), its position in units of a.
    - ``d_t`` (with ``d_t_error``) and ``half_turn_residual`` from the cell's ``corner_check`` (P: d on FV;
      Neovius and the batwing: q1 on OF).
    """
    from ..model.cells import FACE, SEGMENT
    from ..soap.shape import ElementGeometry, mirror_angles_deg, shape_gradient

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
    # the patch's corners: the one particle on each cell edge the surface crosses
    out["corners_a"] = {}
    for s, name in enumerate(cell.segment_names):
        on = np.flatnonzero(seg & (state.constraint == s))
        if len(on) == 1 and not (cell.surface_lines >> s) & 1:
            out["corners_a"][name] = [float(v) for v in X[on[0]] / size]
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
                # one coordinate axis for both, or one per segment (Neovius: q1.z + q1'.y)
                axes = pair["axis"] if isinstance(pair["axis"], list) else [pair["axis"]] * 2
                total = X[ends[0][0], axes[0]] + X[ends[1][0], axes[1]]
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


def intersecting_triangle_pairs(vertices: np.ndarray, faces: np.ndarray, chunk: int = 200_000) -> np.ndarray:
    """The pairs of triangles that share no vertex and intersect (an edge of one crosses the other);
    empty for an embedded mesh.  Candidates come from a cKDTree of the centroids within twice the
    largest centroid-to-corner distance, so no pair that could touch is missed."""
    from scipy.spatial import cKDTree

    p = vertices[faces]
    centroid = p.mean(axis=1)
    reach = float(np.linalg.norm(p - centroid[:, None], axis=2).max())
    pairs = cKDTree(centroid).query_pairs(2 * reach, output_type="ndarray")
    found = []
    for start in range(0, len(pairs), chunk):
        i, j = pairs[start:start + chunk].T
        fi, fj = faces[i], faces[j]
        apart = ~(fi[:, :, None] == fj[:, None, :]).any(axis=(1, 2))
        i, j = i[apart], j[apart]
        hit = _edges_cross(p[i], p[j]) | _edges_cross(p[j], p[i])
        found.append(np.stack([i[hit], j[hit]], axis=1))
    return np.concatenate(found) if found else np.empty((0, 2), np.int64)


def _edges_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per pair, whether an edge of triangle ``a`` passes through the inside of triangle ``b``
    (signed volumes: the edge's ends on opposite sides of b's plane, and the edge on the same side
    of b's three edges)."""
    hit = np.zeros(len(a), bool)
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    normal = np.cross(b1 - b0, b2 - b0)
    for k in range(3):
        s, t = a[:, k], a[:, (k + 1) % 3]
        ds = np.einsum("ij,ij->i", s - b0, normal)
        dt = np.einsum("ij,ij->i", t - b0, normal)
        crosses = ds * dt < 0
        u = t - s
        v0 = np.einsum("ij,ij->i", np.cross(b0 - s, b1 - s), u)
        v1 = np.einsum("ij,ij->i", np.cross(b1 - s, b2 - s), u)
        v2 = np.einsum("ij,ij->i", np.cross(b2 - s, b0 - s), u)
        inside = ((v0 > 0) & (v1 > 0) & (v2 > 0)) | ((v0 < 0) & (v1 < 0) & (v2 < 0))
        hit |= crosses & inside
    return hit

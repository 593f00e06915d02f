"""Figures of a patch (seed text section 4), measured on the state alone."""

from __future__ import annotations

import numpy as np

from .cells import Cell
from .constraints import CellConstraints
from .state import NetState, edge_counts, has_repeated_directed_edge
from .topology import boundary_spring_mask, spring_lengths


def triangle_areas(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    p = positions[triangles]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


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


def patch_metrics(cell: Cell, constraints: CellConstraints, state: NetState, ideal_length: float) -> dict:
    size = constraints.size
    lengths = spring_lengths(state)
    deviation = np.abs(lengths - state.rest_lengths) / state.rest_lengths
    area = float(triangle_areas(state.positions, state.triangles).sum())
    per_cell = cell.copies_per_unit_cell * area / size**2
    boundary = boundary_spring_mask(state)
    return {
        "particles": state.particle_count,
        "springs": state.spring_count,
        "triangles": len(state.triangles),
        "boundary_springs": int(boundary.sum()),
        "module_triangles": cell.group_order * len(state.triangles),
        "ideal_length": float(ideal_length),
        "valence_histogram": valence_histogram(state),
        "mean_length_deviation": float(deviation.mean()),
        "length_deviation_spread": float(deviation.std()),
        "mean_length": float(lengths.mean()),
        "length_cv": float(lengths.std() / lengths.mean()),
        "patch_area": area,
        "module_area": cell.group_order * area,
        "area_per_unit_cell": per_cell,
        "area_error": per_cell / cell.reference_area - 1.0,
        "thesis_radius_deviation": thesis_radius_deviation(cell, state, size),
        "constraint_residual_max_a": float(constraints.residuals(state).max() / size),
    }


def euler_characteristic(vertex_count: int, faces: np.ndarray) -> int:
    edges, _ = edge_counts(faces)
    return int(vertex_count - len(edges) + len(faces))


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """The boundary of a manifold triangle mesh as loops of vertex indices."""
    edges, counts = edge_counts(faces)
    boundary = edges[counts == 1]
    nxt: dict[int, list[int]] = {}
    for a, b in boundary:
        nxt.setdefault(int(a), []).append(int(b))
        nxt.setdefault(int(b), []).append(int(a))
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


def is_manifold(vertex_count: int, faces: np.ndarray) -> bool:
    """Every edge in one or two faces, consistently oriented, every vertex a single fan."""
    if has_repeated_directed_edge(faces):
        return False
    edges, counts = edge_counts(faces)
    if (counts > 2).any():
        return False
    incident = np.bincount(faces.ravel(), minlength=vertex_count)
    inner_edges = np.bincount(edges[counts == 2].ravel(), minlength=vertex_count)
    boundary_degree = np.bincount(edges[counts == 1].ravel(), minlength=vertex_count)
    fans = incident - inner_edges  # 0 around an interior vertex, 1 per fan at a boundary vertex
    interior = boundary_degree == 0
    return bool((incident > 0).all() and (fans[interior] == 0).all()
                and (fans[~interior] == 1).all() and (boundary_degree[~interior] == 2).all())

"""The net as a disk: the invariants every engine keeps, the chart they are checked in, the springs' figures.

A patch is a triangulated disk whose boundary lies on the cell's mirrors and straight lines.  Both
engines check it after a topology change; the thesis's engine also triangulates in the chart
(thesis/topology.py).
"""

from __future__ import annotations

import numpy as np

from .cells import Cell
from .errors import TopologyError
from .mesh import edge_incidence, signed_areas_2d
from .state import NetState


def chart_coordinates(cell: Cell, positions: np.ndarray, size: float) -> np.ndarray:
    """(n, 2) coordinates of particles in the cell's chart: the base plane straightened so that the
    mirrors the patch spans between become straight sides (thesis/topology.py tells why)."""
    if not cell.chart:
        return np.stack([positions @ cell.base_u, positions @ cell.base_v], axis=1) / size
    distance = cell.face_offsets - positions @ cell.face_normals.T / size  # >= 0 inside the cell
    return np.stack([distance[:, f0] / (distance[:, f0] + distance[:, f1]) for f0, f1 in cell.chart], axis=1)


def check_disk(cell: Cell, state: NetState, size: float, chart: bool = True) -> None:
    """Raise :class:`TopologyError` unless the net is a triangulated disk whose every boundary spring lies
    on a face that holds both its particles (a mirror) or on a straight line of the surface (its faces,
    if any contain it, do not matter).

    With ``chart``, also no triangle may be folded in the chart (true right after a topology pass;
    particles may fold triangles while they move between passes).
    """
    tris = state.triangles
    n = state.particle_count
    used = np.zeros(n, bool)
    used[tris.ravel()] = True
    if not used.all():
        raise TopologyError(f"{int((~used).sum())} particles are in no triangle")
    edges, counts, repeated = edge_incidence(tris)
    if repeated:
        raise TopologyError("a directed edge is used twice (non-manifold or inconsistent orientation)")
    if (counts > 2).any():
        raise TopologyError("a spring is in more than two triangles")
    if len(edges) != len(state.springs) or not np.array_equal(edges, state.springs):
        raise TopologyError("the springs are not the edges of the triangles")
    chi = n - len(edges) + len(tris)
    if chi != 1:
        raise TopologyError(f"V - E + F = {chi}, not 1")
    boundary = edges[counts == 1]
    i, j = boundary[:, 0], boundary[:, 1]
    held = ((state.on_faces[i] & state.on_faces[j]) != 0) | (
        (state.on_segments[i] & state.on_segments[j] & cell.surface_lines) != 0)
    if not held.all():
        raise TopologyError(f"{int((~held).sum())} boundary springs lie on no mirror and no straight line")
    degree = np.bincount(boundary.ravel(), minlength=n)
    if ((degree != 0) & (degree != 2)).any():
        raise TopologyError("the boundary is not a simple loop")
    if boundary_loop_count(boundary, n) != 1:
        raise TopologyError("the boundary is not one loop")
    if chart and (signed_areas_2d(chart_coordinates(cell, state.positions, size), tris) <= 0).any():
        raise TopologyError("a triangle is folded in the chart")


def boundary_loop_count(boundary_edges: np.ndarray, n: int) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(boundary_edges) == 0:
        return 0
    g = coo_matrix((np.ones(len(boundary_edges)), (boundary_edges[:, 0], boundary_edges[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    return len(np.unique(labels[np.unique(boundary_edges)]))


def spring_lengths(state: NetState) -> np.ndarray:
    """(e,) the springs' lengths."""
    d = state.positions[state.springs[:, 1]] - state.positions[state.springs[:, 0]]
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def boundary_spring_mask(state: NetState) -> np.ndarray:
    """Per spring, True when it is in one triangle (state.springs are the triangles' sorted edges)."""
    return edge_incidence(state.triangles)[1] == 1

"""Tangential relaxation of a patch: springs at the mean edge length move the particles along the
surface (free particles in their tangent plane, mirror particles along their mirror's curve, line
particles along their line), so the shape changes only to second order."""

from __future__ import annotations

import numpy as np

from ..model.cells import FREE
from ..model.mesh import triangle_cross, vertex_normals
from ..model.state import Patch
from .edge_topology import EdgeTopology, TopologyCache, constrained_edges

RELAX_STEP = 0.4  # the fraction of the spring force a relaxation iteration moves a particle by
RELAX_RENORMAL = 5  # iterations between updates of the normals and sliding directions
RELAX_MAX_FRACTION = 0.2  # the largest move, as a fraction of the shortest incident edge
RELAX_CHECK_EVERY = 4  # iterations between the checks for turned triangles


def spring_operator(topology: EdgeTopology, kind, mask, geo):
    """The signed, scaled incidence of the spring forces (cached on the topology for read-only ``kind``
    and ``mask``): the force on a free particle is the mean of its springs' pulls (1/valence each), a
    particle on a curve or line feels only the springs along it (1/2 each)."""
    cached = topology.relax_operator
    if (cached is not None and cached[0] is kind and cached[1] is mask
            and not kind.flags.writeable and not mask.flags.writeable):
        return cached[2]
    import scipy.sparse as sp

    E = topology.E
    n = topology.n
    free = kind == FREE
    _, constrained = constrained_edges(topology, mask, geo)
    row = np.repeat(np.arange(n), topology.valence)
    w = np.where(free[row], 1.0 / np.maximum(topology.valence, 1)[row],
                 np.where(constrained[topology.neighbour_edge], 0.5, 0.0))
    B = sp.csr_matrix((np.where(topology.at_first_end, w, -w), topology.neighbour_edge, topology.neighbour_start),
                      shape=(n, len(E)))
    topology.relax_operator = (kind, mask, B)
    return B


def relax_tangential(patch: Patch, geo, iters: int, topologies: TopologyCache | None = None) -> Patch:
    """Tangential springs (rest length = current mean edge length; with the patch's target factors,
    the mean sized length times each spring's factor).  Free particles move
    in their tangent plane, mirror particles along the boundary curve, particles on a line
    of the surface along the line; nothing else moves.  The shape changes only to second
    order (re-solve the shape afterwards)."""
    if iters <= 0:
        return patch
    X, T, kind, constraint, mask = patch.positions, patch.triangles, patch.kind, patch.constraint, patch.mask
    topology = (topologies or TopologyCache()).of(T, len(X))
    E = topology.E
    n = len(X)
    B = spring_operator(topology, kind, mask, geo)
    free = (kind == FREE)[:, None]
    freef = free.astype(np.float64)
    X = X.copy()
    e0, e1 = np.ascontiguousarray(E[:, 0]), np.ascontiguousarray(E[:, 1])
    rowdot = lambda a, b: np.einsum("ij,ij->i", a, b)
    factors = None if patch.target is None else 0.5 * (patch.target[e0] + patch.target[e1])
    for it in range(iters):
        if it % RELAX_RENORMAL == 0:
            cross = triangle_cross(X, T)
            N = vertex_normals(X, T, cross)
            _, tangent = geo.directions(N, kind, constraint)
            # free particles move in their tangent plane (F - (F.N) N), the others along their curve
            # or line ((F.t) t; t = 0: not at all)
            U = np.where(free, N, tangent)
            sign = np.where(free[:, 0], -1.0, 1.0)
        e = np.take(X, e1, axis=0)
        e -= np.take(X, e0, axis=0)
        l = np.sqrt(rowdot(e, e))
        L0 = l.mean() if factors is None else (l / factors).mean() * factors
        e *= ((l - L0) / l)[:, None]
        Fv = B @ e
        along = sign * rowdot(Fv, U)
        Fv *= freef
        Fv += along[:, None] * U
        # safeguards: move at most RELAX_MAX_FRACTION of the shortest incident edge, and undo the
        # moves of the particles of any triangle that would turn by more than 60 deg
        if it == 0:
            shortest = (np.minimum.reduceat(l[topology.neighbour_edge], topology.neighbour_start[:-1])
                        if len(l) else np.full(n, np.inf))
            X_checked, cross_checked = X.copy(), cross
        step = RELAX_STEP * np.sqrt(rowdot(Fv, Fv))
        scale = RELAX_STEP * np.minimum(1.0, RELAX_MAX_FRACTION * shortest / np.maximum(step, 1e-300))
        Fv *= scale[:, None]
        Fv += X
        X = geo.project(Fv, kind, constraint)
        if it % RELAX_CHECK_EVERY == RELAX_CHECK_EVERY - 1 or it == iters - 1:
            for _ in range(5):
                cross_now = triangle_cross(X, T)
                turned = rowdot(cross_checked, cross_now) < 0.5 * np.sqrt(
                    rowdot(cross_checked, cross_checked) * rowdot(cross_now, cross_now))
                if not turned.any():
                    break
                undone = np.unique(T[turned].ravel())
                X[undone] = X_checked[undone]
            else:  # the last undo changed X after cross_now
                cross_now = triangle_cross(X, T)
            X_checked, cross_checked = X.copy(), cross_now
    return patch.with_positions(X)

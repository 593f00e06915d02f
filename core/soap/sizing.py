"""Curvature sizing: a target edge length that varies over the patch with the surface's curvature.

The remeshing (remesh.py) takes the factors at the start of each level, from the net the level before
converged to, carries them through the level's edits (a midpoint gets the mean of its edge's ends) as
the patch's ``target``, and measures every edge in units of its local target: an edge i-j counts as
``length / s_ij`` with ``s_ij = (s_i + s_j) / 2`` the mean of its particles' dimensionless factors, so the
uniform rules (split above ``split_threshold * L``, collapse below ``collapse_threshold * L``, the spacing
band, the relaxation's rest length) make edges near ``s_i * L`` everywhere.

The factors come from the net's own curvature.  On a minimal surface the shape operator is ``kappa``
times a reflection (principal curvatures +-kappa), so the normal turns at the rate kappa in every
direction: across an interior edge, the angle between the two triangles' unit normals over the distance
of their centroids estimates kappa there whatever the edge's direction, with no one-sided bias at the
boundary (the angle, not the normals' chord, which saturates on a coarse net).  Per particle: the
area-weighted mean over its triangles of their edges' estimates.  Then

    s = clip((kappa / kappa_mean) ** -sizing_exponent, ratio ** -1/2, ratio ** 1/2),

times ``sizing_mirror`` on the mirrors (the angle the net makes with a mirror grows like ``kappa * h``
of its boundary triangles: a factor below 1 refines a strip along the mirrors at the cost of a few
particles), limited so that neighbours differ by at most the factor ``sizing_gradation``, and scaled so
that the area mean of ``s ** -2`` is 1: the net has about as many triangles as a uniform one at L.  The
exponent 1/2 minimises the area error for a given triangle count (the error density is about
``h**2 kappa**2``, the triangle density ``1/h**2``).  The factors depend only on ratios of
curvatures and on the topology, so they are scale-free.
"""

from __future__ import annotations

import numpy as np

from ..model.mesh import triangle_cross

# a net of fewer particles (the seed's levels) is sized uniformly; the factors start early and grow in
# contrast level by level as the curvature gets resolved (starting at a few hundred made one level jump
# from uniform to sized: its spacing rounds grew the net by half and left slivers)
MIN_PARTICLES = 40
GRADATION_ROUNDS = 64  # bound on the passes that limit neighbouring factors (each passes one edge on)


class CurvatureSizing:
    """The per-particle factors of a patch's target length from its shape."""

    def __init__(self, exponent: float, ratio: float, gradation: float, mirror: float = 1.0):
        self.exponent, self.ratio, self.gradation, self.mirror = exponent, ratio, gradation, mirror

    def factors(self, X: np.ndarray, topology, on_mirror: np.ndarray | None = None) -> np.ndarray:
        """(n,) factors s of the net ``X`` with ``topology`` (edge_topology.EdgeTopology); the particles
        ``on_mirror`` (bool, (n,)) get theirs times ``mirror``."""
        n = topology.n
        if n < MIN_PARTICLES:
            return np.ones(n)
        T = topology.T
        cross = triangle_cross(X, T)
        twice = np.sqrt(np.einsum("ij,ij->i", cross, cross))
        normal = cross / np.maximum(twice, 1e-300)[:, None]
        centroid = np.take(X, T, axis=0).mean(axis=1)
        inner = ~topology.boundary
        f1, f2 = topology.first_half_edge[inner] // 3, topology.second_half_edge[inner] // 3
        # the angle between the normals (not their chord, which saturates on a coarse net) over the distance
        turn = 2 * np.arcsin(np.minimum(0.5 * np.linalg.norm(normal[f1] - normal[f2], axis=1), 1.0))
        kappa = turn / np.maximum(np.linalg.norm(centroid[f1] - centroid[f2], axis=1), 1e-300)
        faces = np.concatenate([f1, f2])
        per_triangle = (np.bincount(faces, np.concatenate([kappa, kappa]), minlength=len(T))
                        / np.maximum(np.bincount(faces, minlength=len(T)), 1))
        # per particle: the area-weighted mean of its triangles'
        corner_weight = np.repeat(twice, 3)
        weight = np.bincount(T.ravel(), corner_weight, minlength=n)
        k = np.bincount(T.ravel(), corner_weight * np.repeat(per_triangle, 3), minlength=n) / np.maximum(weight, 1e-300)
        mean = (k * weight).sum() / weight.sum()
        if not mean > 0:  # a flat net: nothing to size by
            return np.ones(n)
        bound = np.sqrt(self.ratio)
        s = np.clip(np.maximum(k / mean, 1e-12) ** -self.exponent, 1 / bound, bound)
        if on_mirror is not None:
            s[on_mirror] *= self.mirror
        # bounded gradation: s_i <= gradation * s_j for every edge i-j
        nb, start = topology.neighbours, topology.neighbour_start[:-1]
        has = topology.valence > 0
        for _ in range(GRADATION_ROUNDS):
            limit = np.full(n, np.inf)
            limit[has] = self.gradation * np.minimum.reduceat(s[nb], start[has])
            if (s <= limit).all():
                break
            s = np.minimum(s, limit)
        return s * np.sqrt((weight / s**2).sum() / weight.sum())


def sizing_of(remeshing) -> CurvatureSizing | None:
    """The remeshing's sizing (model.settings.Remeshing, or Settings): None for uniform spacing
    (``sizing_exponent`` 0)."""
    if remeshing.sizing_exponent == 0:
        return None
    return CurvatureSizing(remeshing.sizing_exponent, remeshing.sizing_ratio, remeshing.sizing_gradation,
                           remeshing.sizing_mirror)

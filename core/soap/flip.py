"""Edge flips of a patch's interior edges, as independent sets: towards the valence a particle's angle
sum asks for (:func:`flip_valence`) or towards the mean edge length (:func:`flip_length`).  An edge on
the net's boundary or along an element (a mirror, a line) is never flipped and a flip never makes
one, so the boundary stays covered and the net stays a disk."""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np

from ..model.mesh import cross_rows, triangle_angles
from ..model.state import Patch, frozen
from .edge_topology import TopologyCache, has_edge, independent_winners, sized_lengths


def _angle_sums(X, T, n):
    P = np.take(X, T, axis=0)
    ang = np.empty((len(T), 3))
    for i in range(3):
        u = P[:, (i + 1) % 3] - P[:, i]
        v = P[:, (i + 2) % 3] - P[:, i]
        ang[:, i] = np.arctan2(np.linalg.norm(cross_rows(u, v), axis=1), (u * v).sum(1))
    return np.bincount(T.ravel(), ang.ravel(), minlength=n)


class Quads(NamedTuple):
    """The quadrilaterals around interior edges a-b: a->b is half-edge ``first_corner`` of
    ``first_triangle`` with c opposite, b->a half-edge ``second_corner`` of ``second_triangle`` with d
    opposite."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    first_triangle: np.ndarray
    first_corner: np.ndarray
    second_triangle: np.ndarray
    second_corner: np.ndarray

    def take(self, rows) -> "Quads":
        return Quads(*(field[rows] for field in self))


class FlipNet:
    """The interior edges of a net as quadrilaterals, updated in place by batches of edge flips.

    A batch is an independent set (no two flipped quadrilaterals share a particle), so its flips
    do not interact: each rewrites its two triangles, its own edge and the half-edges of the four
    edges around it, and no topology is rebuilt between the rounds of a flip pass.
    """

    def __init__(self, T, n, mask, topologies: TopologyCache):
        topology = topologies.of(T, n)
        self.n = n
        self.T = T.copy()
        self.triangle_edges = topology.triangle_edges.copy()
        self.first_half_edge, self.second_half_edge = topology.first_half_edge.copy(), topology.second_half_edge.copy()
        self.valence = topology.valence.copy()
        self.edge_keys = topology.edge_keys.copy()  # in the topology's edge order, rewritten by the flips
        self.sorted_keys = topology.edge_keys
        E = topology.E
        # boundary and line edges are never flipped, and a flip never makes one
        self.flippable = np.flatnonzero(~topology.boundary & ((mask[E[:, 0]] & mask[E[:, 1]]) == 0))

    def quads(self, edges) -> Quads:
        h0, h1 = self.first_half_edge[edges], self.second_half_edge[edges]
        f1, i1 = h0 // 3, h0 % 3
        f2, i2 = h1 // 3, h1 % 3
        T = self.T
        return Quads(T[f1, i1], T[f1, (i1 + 1) % 3], T[f1, (i1 + 2) % 3], T[f2, (i2 + 2) % 3], f1, i1, f2, i2)

    def flip(self, edges, quads: Quads):
        a, b, c, d, f1, i1, f2, i2 = quads
        te = self.triangle_edges
        e_bc, e_ca = te[f1, (i1 + 1) % 3], te[f1, (i1 + 2) % 3]
        e_ad, e_db = te[f2, (i2 + 1) % 3], te[f2, (i2 + 2) % 3]
        old = dict(bc=f1 * 3 + (i1 + 1) % 3, ca=f1 * 3 + (i1 + 2) % 3, ad=f2 * 3 + (i2 + 1) % 3,
                   db=f2 * 3 + (i2 + 2) % 3)
        # new triangles f1 = (a, d, c), f2 = (d, b, c)
        self.T[f1] = np.stack([a, d, c], 1)
        self.T[f2] = np.stack([d, b, c], 1)
        te[f1] = np.stack([e_ad, edges, e_ca], 1)
        te[f2] = np.stack([e_db, e_bc, edges], 1)
        for e, h_old, h_new in ((e_ad, old["ad"], f1 * 3), (e_ca, old["ca"], f1 * 3 + 2),
                                (e_db, old["db"], f2 * 3), (e_bc, old["bc"], f2 * 3 + 1)):
            first = self.first_half_edge[e] == h_old
            self.first_half_edge[e[first]] = h_new[first]
            self.second_half_edge[e[~first]] = h_new[~first]
        self.first_half_edge[edges], self.second_half_edge[edges] = f1 * 3 + 1, f2 * 3 + 2
        np.subtract.at(self.valence, a, 1)
        np.subtract.at(self.valence, b, 1)
        np.add.at(self.valence, c, 1)
        np.add.at(self.valence, d, 1)
        self.edge_keys[edges] = np.minimum(c, d).astype(np.int64) * self.n + np.maximum(c, d)
        self.sorted_keys = np.sort(self.edge_keys)


def _not_folding(X, a, b, c, d, cos_min):
    """The flipped triangles (a, d, c) and (d, b, c) keep the orientation of the quadrilateral."""
    Xa, Xb, Xc, Xd = np.take(X, a, axis=0), np.take(X, b, axis=0), np.take(X, c, axis=0), np.take(X, d, axis=0)
    nrm = lambda v: v / (np.sqrt(np.einsum("ij,ij->i", v, v))[:, None] + 1e-300)
    n1 = nrm(cross_rows(Xd - Xa, Xc - Xa))
    n2 = nrm(cross_rows(Xb - Xd, Xc - Xd))
    no = nrm(cross_rows(Xb - Xa, Xc - Xa) + cross_rows(Xa - Xb, Xd - Xb))
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)
    return (dot(n1, n2) > cos_min) & (dot(n1, no) > cos_min) & (dot(n2, no) > cos_min)


FLIP_MIN_ANGLE = 10.0  # degrees: a flip in a sized net makes no triangle thinner, unless one was thinner already


def _not_thinning(X, a, b, c, d):
    """The flipped triangles have no angle below FLIP_MIN_ANGLE, or none below the smallest of the two
    triangles they replace.  A sized net (graded spacing) has skinny quadrilaterals, whose flip for
    valence makes a sliver; a uniform net's are near-regular (it is not checked there: the uniform
    presets' nets stay as they were)."""
    smallest = lambda *tris: np.minimum(*(triangle_angles(X, np.stack(t, 1)).min(axis=1) for t in tris))
    return smallest((a, d, c), (d, b, c)) >= np.minimum(smallest((a, b, c), (b, a, d)), FLIP_MIN_ANGLE)


def _flip_rounds(patch: Patch, rounds, cos_min, score, topologies: TopologyCache) -> tuple[Patch, int]:
    """Rounds of independent-set flips of the interior edges.  ``score(net, a, b, c, d)`` gives per
    quadrilateral of the :class:`FlipNet` (edge a-b, c and d opposite) the gain of its flip and whether
    it may flip; an edge flips when it may, its gain is positive, c and d share no cell element and are
    not joined yet, and the new triangles do not fold (``cos_min``; in a sized net, nor thin: see
    :func:`_not_thinning`).  The highest gains win."""
    X, T, mask = patch.positions, patch.triangles, patch.mask
    n = len(X)
    total = 0
    net = FlipNet(T, n, mask, topologies)
    flippable = net.flippable
    for _ in range(rounds):
        quads = net.quads(flippable)
        a, b, c, d = quads.a, quads.b, quads.c, quads.d
        gain, ok = score(net, a, b, c, d)
        sel = np.flatnonzero(ok & (gain > 0) & ((mask[c] & mask[d]) == 0))
        if len(sel):
            sel = sel[~has_edge(net.sorted_keys, n, c[sel], d[sel])]
        if len(sel):
            keep = _not_folding(X, a[sel], b[sel], c[sel], d[sel], cos_min)
            if patch.target is not None:  # a sized net
                keep &= _not_thinning(X, a[sel], b[sel], c[sel], d[sel])
            sel = sel[keep]
        if len(sel) == 0:
            break
        win = sel[independent_winners(np.stack([a[sel], b[sel], c[sel], d[sel]], 1), -gain[sel], n)]
        net.flip(flippable[win], quads.take(win))
        total += len(win)
    return (replace(patch, triangles=frozen(net.T)) if total else patch), total


def flip_valence(patch: Patch, rounds: int = 6, cos_min: float = 0.3,
                 topologies: TopologyCache | None = None) -> tuple[Patch, int]:
    """Independent-set edge flips that reduce sum (valence - target)^2; target from the
    angle sum (round(sum/60deg) (+1 on the boundary)).  Never flips boundary or line
    edges, never creates an edge whose particles share a cell element.  (new patch, flips)."""
    topologies = topologies or TopologyCache()
    X, T = patch.positions, patch.triangles
    n = len(X)
    boundary_vertices = np.zeros(n, bool)
    topology = topologies.of(T, n)
    boundary_vertices[topology.E[topology.boundary].ravel()] = True
    wanted = np.rint(_angle_sums(X, T, n) / (np.pi / 3)) + boundary_vertices
    wanted = np.maximum(wanted, 2).astype(np.int64)

    def score(net, a, b, c, d):
        r = net.valence - wanted
        # sum (v - t)^2 before minus after: a and b lose an edge, c and d gain one
        return 2 * (r[a] + r[b] - r[c] - r[d]) - 4, (net.valence[a] > 3) & (net.valence[b] > 3)

    return _flip_rounds(patch, rounds, cos_min, score, topologies)


def flip_length(patch: Patch, rounds: int, margin: float, cos_min: float,
                topologies: TopologyCache | None = None) -> tuple[Patch, int]:
    """Flip unconstrained edges whose flipped diagonal is closer to the mean edge length
    (relative improvement > margin; lengths sized by the patch's target factors); the new triangles
    must not fold.  (new patch, flips)."""
    X, target = patch.positions, patch.target
    n = len(X)

    def score(net, a, b, c, d):
        lengths = sized_lengths(X, np.stack([net.edge_keys // n, net.edge_keys % n], 1), target)
        mean = lengths.mean()
        flipped = sized_lengths(X, np.stack([c, d], 1), target)
        gain = np.abs(lengths[net.flippable] / mean - 1) - np.abs(flipped / mean - 1)
        return gain, gain > margin

    return _flip_rounds(patch, rounds, cos_min, score, topologies or TopologyCache())

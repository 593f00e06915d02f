"""Edge collapses of a patch, as independent sets: particle a merges into its neighbour b where the
constraints allow it (a fixed particle never goes; a constrained one only along its own element), the
link condition holds, and the merged net neither folds nor gets too long an edge."""

from __future__ import annotations

import numpy as np

from ..model.cells import FIXED
from ..model.mesh import cross_rows
from ..model.state import Patch, frozen
from .edge_topology import TopologyCache, has_edge, independent_winners, sized_lengths


def collapse_short(patch: Patch, geo, Lmin: float, Lmax: float, rounds: int = 3, select=None,
                   topologies: TopologyCache | None = None) -> tuple[Patch, int]:
    """Independent-set collapses of edges shorter than Lmin (or flagged by ``select(X, topology, mask, target)``);
    (new patch, collapses).  a -> b allowed when a is not fixed, mask(a) is a subset of mask(b), a
    constrained a only along its constrained edge, link condition, no new edge sharing a cell
    element it should not, no fold, no edge longer than Lmax (lengths sized by the patch's target
    factors; the merged particle keeps b's).  Equal masks collapse to the midpoint."""
    topologies = topologies or TopologyCache()
    X, T, kind, constraint, mask = patch.positions, patch.triangles, patch.kind, patch.constraint, patch.mask
    target = patch.target
    total = 0
    for _ in range(rounds):
        n = len(X)
        topology = topologies.of(T, n)
        E = topology.E
        l = sized_lengths(X, E, target)
        candidates = np.nonzero((l < Lmin) if select is None else select(X, topology, mask, target))[0]
        if len(candidates) == 0:
            break
        # both directions
        a = np.concatenate([E[candidates, 0], E[candidates, 1]])
        b = np.concatenate([E[candidates, 1], E[candidates, 0]])
        edge = np.concatenate([candidates, candidates])
        mask_a, mask_b = mask[a], mask[b]
        common_mask = mask_a & mask_b
        on_line = (common_mask & geo.segment_bits) != 0
        constrained = topology.boundary[edge] | on_line
        ok = (kind[a] != FIXED) & ((mask_a & ~mask_b) == 0) & ((mask_a == 0) | (constrained & (common_mask == mask_a)))
        # interior edge joining two boundary particles is never collapsed
        ok &= ~((~topology.boundary[edge]) & (mask_a != 0) & (mask_b != 0) & ~on_line)
        a, b, edge = a[ok], b[ok], edge[ok]
        if len(a) == 0:
            break
        # the ring of a: ring[j] is a neighbour of a[ring_of[j]]
        valence = topology.valence[a]
        ring_of = np.repeat(np.arange(len(a)), valence)
        offset = np.arange(valence.sum()) - np.repeat(np.cumsum(valence) - valence, valence)
        ring = topology.neighbours[topology.neighbour_start[a][ring_of] + offset]
        b_of_ring = b[ring_of]
        is_b = ring == b_of_ring
        shared = has_edge(topology.edge_keys, n, ring, b_of_ring) & ~is_b
        shared_count = np.bincount(ring_of, shared, minlength=len(a))
        link_ok = shared_count == np.where(topology.boundary[edge], 1, 2)
        # new edges b-w (w in ring(a), not b, not already neighbour of b)
        new_edge = ~is_b & ~shared
        bad_bits = ((mask[b_of_ring] & mask[ring]) & ~(mask[a[ring_of]] & mask[ring])) != 0
        # target position: the midpoint when both ends may go there, else b
        to_midpoint = (mask[a] == mask[b]) & (kind[b] != FIXED)
        pos = np.where(to_midpoint[:, None], 0.5 * (np.take(X, a, axis=0) + np.take(X, b, axis=0)),
                       np.take(X, b, axis=0))
        # edges from the merged particle (at pos, not at b) to a's ring must not become too long
        reach = np.linalg.norm(np.take(X, ring, axis=0) - pos[ring_of], axis=1)
        if target is not None:
            reach /= 0.5 * (target[ring] + target[b_of_ring])
        too_long = reach > Lmax
        bad = np.bincount(ring_of, new_edge & (bad_bits | too_long), minlength=len(a)) > 0
        # fold test on the star of a: its triangles not containing b (star_of as ring_of)
        triangles_of, triangles_start = topology.vertex_triangles()
        star_size = triangles_start[a + 1] - triangles_start[a]
        star_of = np.repeat(np.arange(len(a)), star_size)
        offset = np.arange(star_size.sum()) - np.repeat(np.cumsum(star_size) - star_size, star_size)
        Tf = T[triangles_of[triangles_start[a][star_of] + offset]]
        kept_triangle = ~(Tf == b[star_of][:, None]).any(1)
        P = np.take(X, Tf, axis=0)
        u_old = cross_rows(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        Pn = P.copy()
        is_a = Tf == a[star_of][:, None]
        Pn[is_a] = pos[star_of][np.nonzero(is_a)[0]]
        b_moves = (Tf == b[star_of][:, None]) & to_midpoint[star_of][:, None]
        Pn[b_moves] = pos[star_of][np.nonzero(b_moves)[0]]
        u_new = cross_rows(Pn[:, 1] - Pn[:, 0], Pn[:, 2] - Pn[:, 0])
        cosang = (u_old * u_new).sum(1) / (np.linalg.norm(u_old, axis=1) * np.linalg.norm(u_new, axis=1) + 1e-300)
        # a triangle whose three particles share an element would lie in a mirror
        corner_bits = np.where(is_a, mask[b[star_of]][:, None], mask[Tf]).T
        shared_bits = corner_bits[0] & corner_bits[1] & corner_bits[2]
        bad_triangle = kept_triangle & ((cosang < 0.5) | (shared_bits != 0))
        fold = np.bincount(star_of, bad_triangle, minlength=len(a)) > 0
        good = link_ok & ~bad & ~fold
        a, b, edge, pos = a[good], b[good], edge[good], pos[good]
        if len(a) == 0:
            break
        # dedupe edge (both directions may be good): keep the first
        _, first = np.unique(edge, return_index=True)
        a, b, pos, edge = a[first], b[first], pos[first], edge[first]
        # independent set on ring(a) U ring(b)
        valence_a, valence_b = topology.valence[a], topology.valence[b]
        W = int(max(valence_a.max(), valence_b.max()))
        items = np.full((len(a), 2 * W + 2), -1, np.int64)
        items[:, 0], items[:, 1] = a, b
        for ends, first_column, counts in ((a, 2, valence_a), (b, 2 + W, valence_b)):
            j = np.arange(W)[None, :]
            valid = j < counts[:, None]
            idx = np.minimum(topology.neighbour_start[ends][:, None] + j, len(topology.neighbours) - 1)
            items[:, first_column:first_column + W] = np.where(valid, topology.neighbours[idx], -1)
        win = independent_winners(items, l[edge], n)
        a, b, pos = a[win], b[win], pos[win]
        X = X.copy()
        X[b] = pos
        remap = np.arange(n)
        remap[a] = b
        T = remap[T]
        degenerate = (T[:, 0] == T[:, 1]) | (T[:, 1] == T[:, 2]) | (T[:, 2] == T[:, 0])
        T = T[~degenerate]
        keep = np.ones(n, bool)
        keep[a] = False
        patch = Patch(X, T, kind, constraint, mask, target).kept(keep)
        X, T, kind, constraint, mask = (patch.positions, frozen(patch.triangles), frozen(patch.kind),
                                        frozen(patch.constraint), frozen(patch.mask))
        target = patch.target
        X = geo.project(X, kind, constraint)
        total += len(a)
    return Patch(X, T, kind, constraint, mask, target), total

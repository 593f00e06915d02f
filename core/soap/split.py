"""Edge splits of a patch, all in one batch (red/green refinement): a new particle at each split
edge's midpoint, lifted to the edge's curvature, with the constraint both ends share when the edge is
constrained (a mirror edge's midpoint stays on the mirror, a line edge's on the line) and free else."""

from __future__ import annotations

import numpy as np

from ..model.mesh import vertex_normals
from ..model.state import Patch, frozen
from .edge_topology import TopologyCache, sized_lengths


def _edge_normals(X, T, geo, E, common_mask):
    """Unit normals at both edge ends, projected into the common plane of boundary edges."""
    N = vertex_normals(X, T)
    n0, n1 = np.take(N, E[:, 0], axis=0).copy(), np.take(N, E[:, 1], axis=0).copy()
    face_mask = common_mask & ((1 << geo.face_count) - 1)
    for p in range(geo.face_count):
        sel = (face_mask >> p) & 1 == 1
        if sel.any():
            pn = geo.face_normals[p]
            n0[sel] -= (n0[sel] @ pn)[:, None] * pn
            n1[sel] -= (n1[sel] @ pn)[:, None] * pn
    n0 /= np.linalg.norm(n0, axis=1)[:, None]
    n1 /= np.linalg.norm(n1, axis=1)[:, None]
    return n0, n1


# the corner rotation that puts a triangle's split edges first, by its split pattern (bit i: edge i split)
ROTATION_ONE_SPLIT = np.array([0, 0, 1, 0, 2, 0, 0, 0])
ROTATION_TWO_SPLITS = np.array([0, 0, 0, 0, 0, 2, 1, 0])  # pattern 3 (edge 2 unsplit) -> 0, 5 -> 2, 6 -> 1


def split_long(patch: Patch, geo, Lmax: float, select=None, topologies: TopologyCache | None = None) -> tuple[Patch, int]:
    """Split every edge longer than Lmax (sized by the patch's target factors; or the edges
    ``select(X, topology, mask, target)`` flags) in one batch (red/green patterns); (new patch, splits).
    Midpoints get the common constraint of a constrained edge and the mean target factor of its ends."""
    X, T, kind, constraint, mask = patch.positions, patch.triangles, patch.kind, patch.constraint, patch.mask
    n = len(X)
    topology = (topologies or TopologyCache()).of(T, n)
    E = topology.E
    e = np.take(X, E[:, 1], axis=0) - np.take(X, E[:, 0], axis=0)
    if select is not None:
        split = select(X, topology, mask, patch.target)
    elif patch.target is None:
        split = np.linalg.norm(e, axis=1) > Lmax
    else:
        split = sized_lengths(X, E, patch.target) > Lmax
    count = int(split.sum())
    if count == 0:
        return patch, 0
    Es = E[split]
    common_mask = mask[Es[:, 0]] & mask[Es[:, 1]]
    constrained = topology.boundary[split] | ((common_mask & geo.segment_bits) != 0)
    common_mask = np.where(constrained, common_mask, 0)
    mid = 0.5 * (np.take(X, Es[:, 0], axis=0) + np.take(X, Es[:, 1], axis=0))
    n0, n1 = _edge_normals(X, T, geo, Es, common_mask)
    nm = n0 + n1
    nm /= np.linalg.norm(nm, axis=1)[:, None]
    h = ((n1 - n0) * e[split]).sum(1) / 8.0
    h[(common_mask & geo.segment_bits) != 0] = 0.0          # straight lines stay straight
    mid += h[:, None] * nm
    new_kind, new_constraint = geo.constraint_of_mask(common_mask)
    new_id = np.full(len(E), -1, np.int64)
    new_id[split] = n + np.arange(count)
    X2 = np.vstack([X, mid])
    kind2 = frozen(np.concatenate([kind, new_kind]))
    constraint2 = frozen(np.concatenate([constraint, new_constraint]))
    mask2 = frozen(np.concatenate([mask, common_mask]))
    X2 = geo.project(X2, kind2, constraint2)
    target2 = None if patch.target is None else np.concatenate(
        [patch.target, 0.5 * (patch.target[Es[:, 0]] + patch.target[Es[:, 1]])])
    # triangles
    triangle_edges = topology.triangle_edges
    S = split[triangle_edges]
    pattern = S[:, 0] * 1 + S[:, 1] * 2 + S[:, 2] * 4
    splits_of = S.sum(1)
    out = [T[splits_of == 0]]
    for k, rotation in ((1, ROTATION_ONE_SPLIT), (2, ROTATION_TWO_SPLITS)):
        f = np.nonzero(splits_of == k)[0]
        if len(f) == 0:
            continue
        r = rotation[pattern[f]]
        idx = (np.arange(3)[None, :] + r[:, None]) % 3
        v = T[f][np.arange(len(f))[:, None], idx]
        me = new_id[triangle_edges[f][np.arange(len(f))[:, None], idx]]
        if k == 1:
            m0 = me[:, 0]
            out.append(np.stack([v[:, 0], m0, v[:, 2]], 1))
            out.append(np.stack([m0, v[:, 1], v[:, 2]], 1))
        else:
            m0, m1 = me[:, 0], me[:, 1]
            out.append(np.stack([m0, v[:, 1], m1], 1))
            dA = np.linalg.norm(np.take(X2, v[:, 0], axis=0) - np.take(X2, m1, axis=0), axis=1)
            dB = np.linalg.norm(np.take(X2, m0, axis=0) - np.take(X2, v[:, 2], axis=0), axis=1)
            useA = dA <= dB
            out.append(np.where(useA[:, None], np.stack([v[:, 0], m0, m1], 1),
                                np.stack([v[:, 0], m0, v[:, 2]], 1)))
            out.append(np.where(useA[:, None], np.stack([v[:, 0], m1, v[:, 2]], 1),
                                np.stack([m0, m1, v[:, 2]], 1)))
    f = np.nonzero(splits_of == 3)[0]
    if len(f):
        v = T[f]
        me = new_id[triangle_edges[f]]
        out += [np.stack([v[:, 0], me[:, 0], me[:, 2]], 1), np.stack([me[:, 0], v[:, 1], me[:, 1]], 1),
                np.stack([me[:, 2], me[:, 1], v[:, 2]], 1), me[:, [0, 1, 2]]]
    T2 = frozen(np.vstack(out).astype(np.int32))
    return Patch(X2, T2, kind2, constraint2, mask2, target2), count

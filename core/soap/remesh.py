"""Adaptive remeshing of a patch (Botsch & Kobbelt 2004), batched: every step acts on an independent set.

A pass at target edge length ``L``: split every edge longer than ``split_factor * L`` (the
settings' ``split_threshold``; red/green refinement, all at once), collapse edges shorter than
``collapse_factor * L`` as an independent set, give every boundary side and line the edge count
``round(length / mean interior edge)``, flip interior edges towards the valence their angle sum
asks for (6 inside a flat star), and relax the particles tangentially; then, where asked, rounds of
:func:`even_out_spacing` cut the tails of the edge-length distribution (the spacing goal: CV <=
0.08), followed by two rounds of valence flips (the length flips can leave a needle triangle at a
sharp corner).  Edges on a boundary element or a line of the surface are never flipped, and only
collapsed along that element, so the boundary stays covered and the feature line stays a line of
springs.  After every pass the net is a valid triangulated disk (the engine checks it).

A level may instead be refined by :func:`subdivide` (the settings' ``subdivided_levels``): every edge
split once, no other edit.

With curvature sizing (sizing.py) the patch carries a target factor per particle, taken at the start
of each level's pass (:func:`sized_patch`), and every length above is measured in units of its local
target (:func:`sized_lengths`); a uniform patch (``target`` None) is remeshed exactly as before.

Each step takes a :class:`~.state.Patch` and returns a new one; inside, ``X`` (n, 3) are its
positions, ``T`` (t, 3) its triangles, ``kind``/``cidx`` the particles' constraints (cells.py) and
``mask`` the combined element bit mask of shape.ElementGeometry.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np

from ..model.cells import FIXED, FREE
from .sizing import sizing_of
from ..model.state import Patch
from ..model.mesh import cross_rows, edge_lengths, sorted_order, triangle_angles, triangle_cross, unique_runs, vertex_normals


def has_edge(sorted_keys: np.ndarray, n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each a-b is an edge, given the sorted keys ``min * n + max`` of the edges."""
    k = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
    i = np.minimum(np.searchsorted(sorted_keys, k), len(sorted_keys) - 1)
    return sorted_keys[i] == k


class EdgeTopology:
    """Edges and incidences of a triangle mesh (rebuilt after each topology edit)."""

    def __init__(self, T, n):
        self.n, self.T = n, T
        F = len(T)
        T64 = T.astype(np.int64, copy=False)
        h0 = T64.ravel()
        h1 = T64[:, [1, 2, 0]].ravel()
        key = np.minimum(h0, h1) * n + np.maximum(h0, h1)
        # one sort gives the unique edges, each half-edge's edge and the edges' half-edges
        uk, inv, order, start = unique_runs(key, n * n)
        cnt = np.diff(np.append(start, len(key)))
        self.key = uk
        self.E = np.stack([uk // n, uk % n], 1)
        self.te = inv.reshape(F, 3)                  # edge of half-edge (v_i, v_i+1)
        self.eh0 = order[start]                       # first half-edge of each edge
        h1 = np.full(len(uk), -1, np.int64)
        two = cnt >= 2
        h1[two] = order[start[two] + 1]
        self.eh1 = h1
        self.bnd = cnt == 1
        # vertex -> neighbours CSR (each vertex's neighbours in increasing order), with the edge of
        # each entry and whether the vertex is the edge's first end
        E0, E1 = self.E[:, 0], self.E[:, 1]
        both, order = sorted_order(np.concatenate([uk, E1 * n + E0]), n * n)
        self.nb = both % n
        ne = len(uk)
        self.nb_edge = order % max(ne, 1)
        self.nb_first = order < ne
        self._relax = None
        self.val = np.bincount(self.E.ravel(), minlength=n)
        self.nb_ptr = np.concatenate([[0], np.cumsum(self.val)])
        self._vertex_tris = None

    def vertex_tris(self):
        if self._vertex_tris is None:
            v = self.T.ravel().astype(np.int64)
            _, o = sorted_order(v, self.n)
            ptr = np.concatenate([[0], np.cumsum(np.bincount(v, minlength=self.n))])
            self._vertex_tris = (o // 3, ptr)
        return self._vertex_tris



_LAST_TOPOLOGY: list = []


def topology_of(T: np.ndarray, n: int) -> EdgeTopology:
    """The topology of ``T``, reused while the same triangle array comes back.

    Every edit here makes a new triangle array (never changes one in place), so the array's
    identity is its version: a pass asks for the topology of an unchanged net many times.
    """
    for cached_T, cached_n, topology in _LAST_TOPOLOGY:
        if cached_T is T and cached_n == n:
            return topology
    topology = EdgeTopology(T, n)
    _LAST_TOPOLOGY[:] = [(T, n, topology)] + _LAST_TOPOLOGY[:1]
    return topology


def sized_lengths(X, E, target) -> np.ndarray:
    """The lengths of the edges ``E``, each in units of the mean target factor of its ends (the patch's
    ``target``, sizing.py); the plain lengths when ``target`` is None (uniform spacing)."""
    lengths = edge_lengths(X, E)
    return lengths if target is None else lengths / (0.5 * (target[E[:, 0]] + target[E[:, 1]]))


def _relax_operator(tp, kind, mask, geo):
    """The signed, scaled incidence of the spring forces (cached on the topology): the force on a
    free particle is the mean of its springs' pulls (1/valence each), a particle on a curve or line
    feels only the springs along it (1/2 each)."""
    cached = tp._relax
    if cached is not None and cached[0] is kind and cached[1] is mask:
        return cached[2]
    import scipy.sparse as sp

    E = tp.E
    n = tp.n
    free = kind == FREE
    cm = mask[E[:, 0]] & mask[E[:, 1]]
    cons = tp.bnd | ((cm & geo.segment_bits) != 0)
    row = np.repeat(np.arange(n), tp.val)
    w = np.where(free[row], 1.0 / np.maximum(tp.val, 1)[row], np.where(cons[tp.nb_edge], 0.5, 0.0))
    B = sp.csr_matrix((np.where(tp.nb_first, w, -w), tp.nb_edge, tp.nb_ptr), shape=(n, len(E)))
    tp._relax = (kind, mask, B)
    return B


RELAX_STEP = 0.4  # the fraction of the spring force a relaxation iteration moves a particle by
RELAX_RENORMAL = 5  # iterations between updates of the normals and sliding directions
RELAX_MAX_FRACTION = 0.2  # the largest move, as a fraction of the shortest incident edge
RELAX_CHECK_EVERY = 4  # iterations between the checks for turned triangles


def relax_tangential(patch: Patch, geo, iters: int) -> Patch:
    """Tangential springs (rest length = current mean edge length; with the patch's target factors,
    the mean sized length times each spring's factor).  Free particles move
    in their tangent plane, mirror particles along the boundary curve, particles on a line
    of the surface along the line; nothing else moves.  The shape changes only to second
    order (re-solve the shape afterwards)."""
    if iters <= 0:
        return patch
    X, T, kind, cidx, mask = patch.positions, patch.triangles, patch.kind, patch.constraint, patch.mask
    tp = topology_of(T, len(X))
    E = tp.E
    n = len(X)
    B = _relax_operator(tp, kind, mask, geo)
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
            d, t = geo.directions(N, kind, cidx)
            # free particles move in their tangent plane (F - (F.N) N), the others along their curve
            # or line ((F.t) t; t = 0: not at all)
            U = np.where(free, N, t)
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
            lmin = np.minimum.reduceat(l[tp.nb_edge], tp.nb_ptr[:-1]) if len(l) else np.full(n, np.inf)
            Xc, u0 = X.copy(), cross
        mn = RELAX_STEP * np.sqrt(rowdot(Fv, Fv))
        sc = RELAX_STEP * np.minimum(1.0, RELAX_MAX_FRACTION * lmin / np.maximum(mn, 1e-300))
        Fv *= sc[:, None]
        Fv += X
        X = geo.project(Fv, kind, cidx)
        if it % RELAX_CHECK_EVERY == RELAX_CHECK_EVERY - 1 or it == iters - 1:
            for _ in range(5):
                u1 = triangle_cross(X, T)
                bad = rowdot(u0, u1) < 0.5 * np.sqrt(rowdot(u0, u0) * rowdot(u1, u1))
                if not bad.any():
                    break
                bv = np.unique(T[bad].ravel())
                X[bv] = Xc[bv]
            else:  # the last undo changed X after u1
                u1 = triangle_cross(X, T)
            Xc, u0 = X.copy(), u1
    return patch.with_positions(X)


def _edge_normals(X, T, geo, E, common):
    """Unit normals at both edge ends, projected into the common plane of boundary edges."""
    N = vertex_normals(X, T)
    n0, n1 = np.take(N, E[:, 0], axis=0).copy(), np.take(N, E[:, 1], axis=0).copy()
    pm = common & ((1 << geo.face_count) - 1)
    for p in range(geo.face_count):
        sel = (pm >> p) & 1 == 1
        if sel.any():
            pn = geo.face_normals[p]
            n0[sel] -= (n0[sel] @ pn)[:, None] * pn
            n1[sel] -= (n1[sel] @ pn)[:, None] * pn
    n0 /= np.linalg.norm(n0, axis=1)[:, None]
    n1 /= np.linalg.norm(n1, axis=1)[:, None]
    return n0, n1


def _edge_groups(tp, mask, geo):
    """Element id (bit index) of each constrained edge (boundary or line edge), -1 else."""
    E = tp.E
    cm = mask[E[:, 0]] & mask[E[:, 1]]
    cons = tp.bnd | ((cm & geo.segment_bits) != 0)
    g = np.full(len(E), -1, np.int64)
    for bit in range(geo.face_count + geo.segment_count):      # segment bits win (processed last)
        sel = cons & ((cm >> bit) & 1 == 1)
        g[sel] = bit
    return g


def boundary_counts(X, tp, mask, geo, L, target=None):
    """Per constrained curve (boundary side / line): choose the edge count k* =
    round(length / L) (lengths sized by the particles' ``target`` factors); return edge flags to split
    (longest first) and to collapse (shortest first) so that the count moves to k*."""
    E = tp.E
    l = sized_lengths(X, E, target)
    g = _edge_groups(tp, mask, geo)
    spl = np.zeros(len(E), bool)
    col = np.zeros(len(E), bool)
    for bit in np.unique(g[g >= 0]):
        idx = np.nonzero(g == bit)[0]
        k = len(idx)
        kstar = max(1, int(np.rint(l[idx].sum() / L)))
        o = idx[np.argsort(l[idx])]
        if kstar > k:
            spl[o[::-1][:min(kstar - k, k)]] = True
        elif kstar < k:
            col[o[:k - kstar]] = True
    return spl, col


def split_long(patch: Patch, geo, Lmax: float, select=None) -> tuple[Patch, int]:
    """Split every edge longer than Lmax (sized by the patch's target factors; or the edges
    ``select(X, topology, mask, target)`` flags) in one batch (red/green patterns); (new patch, splits).
    Midpoints get the common constraint of a constrained edge and the mean target factor of its ends."""
    X, T, kind, cidx, mask = patch.positions, patch.triangles, patch.kind, patch.constraint, patch.mask
    n = len(X)
    tp = topology_of(T, n)
    E = tp.E
    e = np.take(X, E[:, 1], axis=0) - np.take(X, E[:, 0], axis=0)
    if select is not None:
        s = select(X, tp, mask, patch.target)
    elif patch.target is None:
        s = np.linalg.norm(e, axis=1) > Lmax
    else:
        s = sized_lengths(X, E, patch.target) > Lmax
    ns = int(s.sum())
    if ns == 0:
        return patch, 0
    Es = E[s]
    common = mask[Es[:, 0]] & mask[Es[:, 1]]
    constrained = tp.bnd[s] | ((common & geo.segment_bits) != 0)
    common = np.where(constrained, common, 0)
    mid = 0.5 * (np.take(X, Es[:, 0], axis=0) + np.take(X, Es[:, 1], axis=0))
    n0, n1 = _edge_normals(X, T, geo, Es, common)
    nm = n0 + n1
    nm /= np.linalg.norm(nm, axis=1)[:, None]
    h = ((n1 - n0) * e[s]).sum(1) / 8.0
    h[(common & geo.segment_bits) != 0] = 0.0          # straight lines stay straight
    mid += h[:, None] * nm
    nk, nc = geo.constraint_of_mask(common)
    newid = np.full(len(E), -1, np.int64)
    newid[s] = n + np.arange(ns)
    X2 = np.vstack([X, mid])
    kind2 = np.concatenate([kind, nk]); cidx2 = np.concatenate([cidx, nc])
    mask2 = np.concatenate([mask, common])
    X2 = geo.project(X2, kind2, cidx2)
    target2 = None if patch.target is None else np.concatenate(
        [patch.target, 0.5 * (patch.target[Es[:, 0]] + patch.target[Es[:, 1]])])
    # triangles
    S = s[tp.te]
    code = S[:, 0] * 1 + S[:, 1] * 2 + S[:, 2] * 4
    nsp = S.sum(1)
    out = [T[nsp == 0]]
    rot_one = np.array([0, 0, 1, 0, 2, 0, 0, 0])
    rot_two = np.array([0, 0, 0, 0, 0, 2, 1, 0])      # code3 (unsplit 2)->0, 5->2, 6->1
    for k, rot in ((1, rot_one), (2, rot_two)):
        f = np.nonzero(nsp == k)[0]
        if len(f) == 0:
            continue
        r = rot[code[f]]
        idx = (np.arange(3)[None, :] + r[:, None]) % 3
        v = T[f][np.arange(len(f))[:, None], idx]
        me = newid[tp.te[f][np.arange(len(f))[:, None], idx]]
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
    f = np.nonzero(nsp == 3)[0]
    if len(f):
        v = T[f]
        me = newid[tp.te[f]]
        out += [np.stack([v[:, 0], me[:, 0], me[:, 2]], 1), np.stack([me[:, 0], v[:, 1], me[:, 1]], 1),
                np.stack([me[:, 2], me[:, 1], v[:, 2]], 1), me[:, [0, 1, 2]]]
    T2 = np.vstack(out).astype(np.int32)
    return Patch(X2, T2, kind2, cidx2, mask2, target2), ns


def _winners(items, prio, n):
    """Independent set: candidate i (row of items, vertex ids, -1 = unused) wins if it has
    the best (lowest) priority rank at every vertex it claims."""
    k = len(prio)
    rank = np.empty(k, np.int64)
    rank[np.argsort(prio, kind="stable")] = np.arange(k)
    best = np.full(n, k, np.int64)
    flat = items.ravel()
    rr = np.repeat(rank, items.shape[1])
    ok = flat >= 0
    np.minimum.at(best, flat[ok], rr[ok])
    bi = np.where(items >= 0, best[np.maximum(items, 0)], rank[:, None])
    return (bi == rank[:, None]).all(1)


def collapse_short(patch: Patch, geo, Lmin: float, Lmax: float, rounds: int = 3, select=None) -> tuple[Patch, int]:
    """Independent-set collapses of edges shorter than Lmin (or flagged by ``select(X, topology, mask, target)``);
    (new patch, collapses).  a -> b allowed when a is not fixed, mask(a) is a subset of mask(b), a
    constrained a only along its constrained edge, link condition, no new edge sharing a cell
    element it should not, no fold, no edge longer than Lmax (lengths sized by the patch's target
    factors; the merged particle keeps b's).  Equal masks collapse to the midpoint."""
    X, T, kind, cidx, mask = patch.positions, patch.triangles, patch.kind, patch.constraint, patch.mask
    target = patch.target
    total = 0
    for _ in range(rounds):
        n = len(X)
        tp = topology_of(T, n)
        E = tp.E
        l = sized_lengths(X, E, target)
        cand = np.nonzero((l < Lmin) if select is None else select(X, tp, mask, target))[0]
        if len(cand) == 0:
            break
        # both directions
        a = np.concatenate([E[cand, 0], E[cand, 1]])
        b = np.concatenate([E[cand, 1], E[cand, 0]])
        ce = np.concatenate([cand, cand])
        ma, mb = mask[a], mask[b]
        common = ma & mb
        constrained = tp.bnd[ce] | ((common & geo.segment_bits) != 0)
        ok = (kind[a] != FIXED) & ((ma & ~mb) == 0) & ((ma == 0) | (constrained & (common == ma)))
        # interior edge joining two boundary particles is never collapsed
        ok &= ~((~tp.bnd[ce]) & (ma != 0) & (mb != 0) & ((common & geo.segment_bits) == 0))
        a, b, ce = a[ok], b[ok], ce[ok]
        if len(a) == 0:
            break
        # ring of a
        cnt = tp.val[a]
        rep = np.repeat(np.arange(len(a)), cnt)
        off = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        w = tp.nb[tp.nb_ptr[a][rep] + off]
        bb = b[rep]
        isb = w == bb
        shared = has_edge(tp.key, n, w, bb) & ~isb
        nshared = np.bincount(rep, shared, minlength=len(a))
        link_ok = nshared == np.where(tp.bnd[ce], 1, 2)
        # new edges b-w (w in ring(a), not b, not already neighbour of b)
        newe = ~isb & ~shared
        bad_bits = ((mask[bb] & mask[w]) & ~(mask[a[rep]] & mask[w])) != 0
        # target position: the midpoint when both ends may go there, else b
        mid = (mask[a] == mask[b]) & (kind[b] != FIXED)
        pos = np.where(mid[:, None], 0.5 * (np.take(X, a, axis=0) + np.take(X, b, axis=0)), np.take(X, b, axis=0))
        # edges from the merged particle (at pos, not at b) to a's ring must not become too long
        reach = np.linalg.norm(np.take(X, w, axis=0) - pos[rep], axis=1)
        if target is not None:
            reach /= 0.5 * (target[w] + target[bb])
        long_ = reach > Lmax
        bad = np.bincount(rep, newe & (bad_bits | long_), minlength=len(a)) > 0
        # fold test on star(a) triangles not containing b
        vt, vptr = tp.vertex_tris()
        tc = vptr[a + 1] - vptr[a]
        rep2 = np.repeat(np.arange(len(a)), tc)
        off2 = np.arange(tc.sum()) - np.repeat(np.cumsum(tc) - tc, tc)
        f = vt[vptr[a][rep2] + off2]
        Tf = T[f]
        keepf = ~(Tf == b[rep2][:, None]).any(1)
        P = np.take(X, Tf, axis=0)
        u_old = cross_rows(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        Pn = P.copy()
        isa = Tf == a[rep2][:, None]
        Pn[isa] = pos[rep2][np.nonzero(isa)[0]]
        isbm = (Tf == b[rep2][:, None]) & mid[rep2][:, None]
        Pn[isbm] = pos[rep2][np.nonzero(isbm)[0]]
        u_new = cross_rows(Pn[:, 1] - Pn[:, 0], Pn[:, 2] - Pn[:, 0])
        cosang = (u_old * u_new).sum(1) / (np.linalg.norm(u_old, axis=1) * np.linalg.norm(u_new, axis=1) + 1e-300)
        # a triangle whose three particles share an element would lie in a mirror
        tri_bits_new = np.where(isa, mask[b[rep2]][:, None], mask[Tf]).T
        tb = tri_bits_new[0] & tri_bits_new[1] & tri_bits_new[2]
        badf = keepf & ((cosang < 0.5) | (tb != 0))
        fold = np.bincount(rep2, badf, minlength=len(a)) > 0
        good = link_ok & ~bad & ~fold
        a, b, ce, pos, mid = a[good], b[good], ce[good], pos[good], mid[good]
        if len(a) == 0:
            break
        # dedupe edge (both directions may be good): keep the first
        _, first = np.unique(ce, return_index=True)
        a, b, pos, mid, ce = a[first], b[first], pos[first], mid[first], ce[first]
        # independent set on ring(a) U ring(b)
        ra, rb = tp.val[a], tp.val[b]
        W = int(max(ra.max(), rb.max()))
        items = np.full((len(a), 2 * W + 2), -1, np.int64)
        items[:, 0], items[:, 1] = a, b
        for arr, col0, cnts in ((a, 2, ra), (b, 2 + W, rb)):
            j = np.arange(W)[None, :]
            valid = j < cnts[:, None]
            idx = np.minimum(tp.nb_ptr[arr][:, None] + j, len(tp.nb) - 1)
            items[:, col0:col0 + W] = np.where(valid, tp.nb[idx], -1)
        win = _winners(items, l[ce], n)
        a, b, pos = a[win], b[win], pos[win]
        X = X.copy()
        X[b] = pos
        remap = np.arange(n)
        remap[a] = b
        T = remap[T]
        degen = (T[:, 0] == T[:, 1]) | (T[:, 1] == T[:, 2]) | (T[:, 2] == T[:, 0])
        T = T[~degen]
        keep = np.ones(n, bool)
        keep[a] = False
        patch = Patch(X, T, kind, cidx, mask, target).kept(keep)
        X, T, kind, cidx, mask = patch.positions, patch.triangles, patch.kind, patch.constraint, patch.mask
        target = patch.target
        X = geo.project(X, kind, cidx)
        total += len(a)
    return Patch(X, T, kind, cidx, mask, target), total


def _angle_sums(X, T, n):
    P = np.take(X, T, axis=0)
    ang = np.empty((len(T), 3))
    for i in range(3):
        u = P[:, (i + 1) % 3] - P[:, i]
        v = P[:, (i + 2) % 3] - P[:, i]
        ang[:, i] = np.arctan2(np.linalg.norm(cross_rows(u, v), axis=1), (u * v).sum(1))
    return np.bincount(T.ravel(), ang.ravel(), minlength=n)


class _Flips:
    """The interior edges of a net as quadrilaterals, updated in place by batches of edge flips.

    A batch is an independent set (no two flipped quadrilaterals share a particle), so its flips
    do not interact: each rewrites its two triangles, its own edge and the half-edges of the four
    edges around it, and no topology is rebuilt between the rounds of a flip pass.
    """

    def __init__(self, T, n, mask):
        tp = topology_of(T, n)
        self.n = n
        self.T = T.copy()
        self.te = tp.te.copy()
        self.eh0, self.eh1 = tp.eh0.copy(), tp.eh1.copy()
        self.val = tp.val.copy()
        self.ekey = tp.key.copy()
        self.sorted_keys = tp.key
        E = tp.E
        # boundary and line edges are never flipped, and a flip never makes one
        self.inner = np.flatnonzero(~tp.bnd & ((mask[E[:, 0]] & mask[E[:, 1]]) == 0))

    def quads(self, edges):
        """(a, b, c, d, f1, i1, f2, i2): edge a-b, a->b in triangle f1 (corner i1) with c opposite, b->a in
        f2 (corner i2) with d opposite."""
        h0, h1 = self.eh0[edges], self.eh1[edges]
        f1, i1 = h0 // 3, h0 % 3
        f2, i2 = h1 // 3, h1 % 3
        T = self.T
        return (T[f1, i1], T[f1, (i1 + 1) % 3], T[f1, (i1 + 2) % 3], T[f2, (i2 + 2) % 3], f1, i1, f2, i2)

    def flip(self, edges, a, b, c, d, f1, i1, f2, i2):
        te = self.te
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
            first = self.eh0[e] == h_old
            self.eh0[e[first]] = h_new[first]
            self.eh1[e[~first]] = h_new[~first]
        self.eh0[edges], self.eh1[edges] = f1 * 3 + 1, f2 * 3 + 2
        np.subtract.at(self.val, a, 1)
        np.subtract.at(self.val, b, 1)
        np.add.at(self.val, c, 1)
        np.add.at(self.val, d, 1)
        self.ekey[edges] = np.minimum(c, d).astype(np.int64) * self.n + np.maximum(c, d)
        self.sorted_keys = np.sort(self.ekey)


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


def _flip_rounds(patch: Patch, rounds, cos_min, score) -> tuple[Patch, int]:
    """Rounds of independent-set flips of the interior edges.  ``score(fl, a, b, c, d)`` gives per
    quadrilateral of ``fl`` (edge a-b, c and d opposite) the gain of its flip and whether it may
    flip; an edge flips when it may, its gain is positive, c and d share no cell element and are
    not joined yet, and the new triangles do not fold (``cos_min``; in a sized net, nor thin: see
    :func:`_not_thinning`).  The highest gains win."""
    X, T, mask = patch.positions, patch.triangles, patch.mask
    n = len(X)
    total = 0
    fl = _Flips(T, n, mask)
    inner = fl.inner
    for _ in range(rounds):
        a, b, c, d, f1, i1, f2, i2 = fl.quads(inner)
        gain, ok = score(fl, a, b, c, d)
        sel = np.flatnonzero(ok & (gain > 0) & ((mask[c] & mask[d]) == 0))
        if len(sel):
            sel = sel[~has_edge(fl.sorted_keys, n, c[sel], d[sel])]
        if len(sel):
            keep = _not_folding(X, a[sel], b[sel], c[sel], d[sel], cos_min)
            if patch.target is not None:  # a sized net
                keep &= _not_thinning(X, a[sel], b[sel], c[sel], d[sel])
            sel = sel[keep]
        if len(sel) == 0:
            break
        win = sel[_winners(np.stack([a[sel], b[sel], c[sel], d[sel]], 1), -gain[sel], n)]
        fl.flip(inner[win], a[win], b[win], c[win], d[win], f1[win], i1[win], f2[win], i2[win])
        total += len(win)
    return (replace(patch, triangles=fl.T) if total else patch), total


def flip_valence(patch: Patch, rounds: int = 6, cos_min: float = 0.3) -> tuple[Patch, int]:
    """Independent-set edge flips that reduce sum (valence - target)^2; target from the
    angle sum (round(sum/60deg) (+1 on the boundary)).  Never flips boundary or line
    edges, never creates an edge whose particles share a cell element.  (new patch, flips)."""
    X, T = patch.positions, patch.triangles
    n = len(X)
    boundary_vertices = np.zeros(n, bool)
    tp = topology_of(T, n)
    boundary_vertices[tp.E[tp.bnd].ravel()] = True
    tgt = np.rint(_angle_sums(X, T, n) / (np.pi / 3)) + boundary_vertices
    tgt = np.maximum(tgt, 2).astype(np.int64)

    def score(fl, a, b, c, d):
        r = fl.val - tgt
        # sum (v - t)^2 before minus after: a and b lose an edge, c and d gain one
        return 2 * (r[a] + r[b] - r[c] - r[d]) - 4, (fl.val[a] > 3) & (fl.val[b] > 3)

    return _flip_rounds(patch, rounds, cos_min, score)


def flip_length(patch: Patch, rounds: int, margin: float, cos_min: float) -> tuple[Patch, int]:
    """Flip unconstrained edges whose flipped diagonal is closer to the mean edge length
    (relative improvement > margin; lengths sized by the patch's target factors); the new triangles
    must not fold.  (new patch, flips)."""
    X, target = patch.positions, patch.target
    n = len(X)

    def score(fl, a, b, c, d):
        lall = sized_lengths(X, np.stack([fl.ekey // n, fl.ekey % n], 1), target)
        Lm = lall.mean()
        lcd = sized_lengths(X, np.stack([c, d], 1), target)
        gain = np.abs(lall[fl.inner] / Lm - 1) - np.abs(lcd / Lm - 1)
        return gain, gain > margin

    return _flip_rounds(patch, rounds, cos_min, score)


def _max_edge(patch: Patch) -> float:
    """The longest edge (sized by the patch's target factors)."""
    X, T = patch.positions, patch.triangles
    if patch.target is not None:
        return float(sized_lengths(X, topology_of(T, len(X)).E, patch.target).max())
    P = np.take(X, T, axis=0)
    return np.sqrt(max(((P[:, 1] - P[:, 0]) ** 2).sum(1).max(), ((P[:, 2] - P[:, 1]) ** 2).sum(1).max(),
                       ((P[:, 0] - P[:, 2]) ** 2).sum(1).max()))


def mean_edge_length(patch: Patch) -> float:
    """The mean edge length (sized by the patch's target factors)."""
    X = patch.positions
    return float(sized_lengths(X, topology_of(patch.triangles, len(X)).E, patch.target).mean())


def even_out_spacing(patch: Patch, geo, rounds: int, band: float = 1.25, relax_iterations: int = 3) -> tuple[Patch, int]:
    """Rounds that cut the tails of the edge-length distribution: split edges longer than ``band``
    times the mean, collapse those shorter than ``2 - band`` times it, each followed by tangential
    relaxation, and length flips (an edge flips when its other diagonal is closer to the mean).

    A pass at a halved L splits every edge, so the refined net keeps the shapes of the coarse
    triangles (the seed's right triangles, sheared), which relaxation and valence flips cannot
    undo: every interior particle already has valence 6.  Splitting and collapsing the outliers
    creates the 5/7 valence defects that let the lattice fit the patch's corners and sides.
    With target factors on the patch, every length is measured in units of its local target (the
    tails of the sized distribution are cut).  Returns the new patch and the number of edits.
    """
    edits = 0
    for _ in range(rounds):
        patch, splits = split_long(patch, geo, band * mean_edge_length(patch))
        patch = relax_tangential(patch, geo, relax_iterations)
        mean = mean_edge_length(patch)
        patch, collapses = collapse_short(patch, geo, (2 - band) * mean, band * mean, rounds=2)
        patch = relax_tangential(patch, geo, relax_iterations)
        patch, flips = flip_length(patch, rounds=2, margin=0.02, cos_min=0.3)
        edits += splits + collapses + flips
    return patch, edits


def remesh_stages(settings, L: float, spacing_rounds: int, final_relax: int, subdivided: bool = False,
                  grid: bool = False) -> list:
    """A level's remeshing as steps ``step(patch, geo, counts) -> patch`` that a solver may run as
    separate iterations (each leaves a valid net): per pass (``remesh_passes``) the Botsch-Kobbelt
    :func:`refine_pass` at target length ``L`` and its :func:`settle_pass` (two steps: a live tick
    holds one of them), or where the level is ``subdivided`` one :func:`subdivide` instead of the
    passes; then ``spacing_rounds`` :func:`spacing_round` rounds, then ``final_relax`` tangential
    relaxations when asked.  A ``grid`` level is one step, the net rebuilt as a curvature-line grid
    (curvature_grid.py), and nothing else: any relaxation would move it off the grid."""
    if grid:
        from .curvature_grid import rebuild_as_grid

        return [partial(rebuild_as_grid, L=L)]
    refine = [subdivide] if subdivided else [partial(refine_pass, L=L, settings=settings),
                                             partial(settle_pass, settings=settings)]
    spacing = [partial(spacing_round, settings=settings, last=k == spacing_rounds - 1) for k in range(spacing_rounds)]
    stages = (refine + spacing) * (1 if subdivided else settings.remesh_passes)
    if final_relax:
        stages.append(lambda patch, geo, counts: relax_tangential(patch, geo, final_relax))
    return stages


def subdivide(patch: Patch, geo, counts: dict) -> Patch:
    """Midpoint subdivision: every edge split once (each triangle into four), the midpoints lifted to
    the edge's curvature and projected onto their elements (:func:`split_long`).  The net at half the
    length with the same triangle shapes, so the same spacing figures, at a fraction of a remeshing
    pass's cost."""
    patch, splits = split_long(patch, geo, 0.0)  # every edge is longer than 0
    _count(counts, splits=splits, collapses=0, flips=0, spacing_edits=0)
    return patch


def remesh_pass(patch: Patch, geo, L: float, settings, spacing_rounds: int, counts: dict | None = None) -> Patch:
    """One whole pass: :func:`refine_pass` and :func:`settle_pass`, then ``spacing_rounds`` rounds of
    :func:`spacing_round`."""
    counts = {} if counts is None else counts
    patch = settle_pass(refine_pass(patch, geo, counts, L, settings), geo, counts, settings)
    for k in range(spacing_rounds):
        patch = spacing_round(patch, geo, counts, settings, last=k == spacing_rounds - 1)
    return patch


# collapse rounds of a sized refine pass: the factors change from level to level, and with one round
# the last level (which has no spacing rounds) keeps fewer particles than the levels before it had
# after theirs, so the area error's ratio per halving drifts (the batwing: 5.0 with one round, 4.0-4.1
# with two)
SIZED_COLLAPSE_ROUNDS = 2


def refine_pass(patch: Patch, geo, counts: dict, L: float, settings) -> Patch:
    """The edits of a Botsch-Kobbelt pass at target edge length ``L`` with the settings'
    ``split_threshold`` and ``collapse_threshold`` (the valence flips and the relaxation follow in
    :func:`settle_pass`); ``counts`` gets the edit counts added."""
    split_factor, collapse_factor = settings.split_threshold, settings.collapse_threshold
    patch = sized_patch(patch, geo, settings)
    splits = 0
    while True:
        patch, k = split_long(patch, geo, split_factor * L)
        splits += k
        if k == 0 or _max_edge(patch) <= split_factor * L:
            break
    # a sized net also follows its new factors here (collapses are an independent set per round)
    patch, collapses = collapse_short(patch, geo, collapse_factor * L, split_factor * L,
                                      rounds=1 if patch.target is None else SIZED_COLLAPSE_ROUNDS)

    def counts_of(X, tp, mask, target):
        inner = sized_lengths(X, tp.E, target)[_edge_groups(tp, mask, geo) < 0]
        return boundary_counts(X, tp, mask, geo, inner.mean() if len(inner) >= 10 else L, target)

    # boundary sides and lines: as many edges as the interior spacing asks for
    patch, k = split_long(patch, geo, 0, select=lambda X, tp, mask, target: counts_of(X, tp, mask, target)[0])
    splits += k
    patch, k = collapse_short(patch, geo, 0, split_factor * L, rounds=4,  # an independent set per round
                              select=lambda X, tp, mask, target: counts_of(X, tp, mask, target)[1])
    collapses += k
    _count(counts, splits=splits, collapses=collapses, spacing_edits=0)
    return patch


def settle_pass(patch: Patch, geo, counts: dict, settings) -> Patch:
    """The rest of a Botsch-Kobbelt pass: valence flips and ``relax_iterations`` tangential relaxations."""
    patch, flips = flip_valence(patch)
    _count(counts, flips=flips)
    return relax_tangential(patch, geo, settings.relax_iterations)


def sized_patch(patch: Patch, geo, settings) -> Patch:
    """The patch with the target factors of the settings' sizing (sizing.py) for its present shape
    (None: uniform spacing).  Taken at the start of each level, from the net the last level converged
    to, and carried through the level's edits: factors taken again after every edit would follow
    the noise of unsolved particles (it raises the curvature estimate, so smaller targets, more
    splits and more noise: the net grows round by round and makes slivers)."""
    sizing = sizing_of(settings)
    if sizing is None:
        return patch if patch.target is None else replace(patch, target=None)
    X = patch.positions
    on_mirror = (patch.mask & geo.mirror_bits) != 0
    return replace(patch, target=sizing.factors(X, topology_of(patch.triangles, len(X)), on_mirror))


def spacing_round(patch: Patch, geo, counts: dict, settings, last: bool) -> Patch:
    """One round of :func:`even_out_spacing` (band ``spacing_band``); after the ``last`` one, valence
    flips once more: the length flips can leave a particle of too low a valence (a needle triangle
    at a sharp corner) that relaxation cannot open.  A net of the seed's few triangles is left as it is."""
    if len(patch.positions) <= 30:
        return patch
    patch, edits = even_out_spacing(patch, geo, 1, settings.spacing_band)
    flips = 0
    if last:
        patch, flips = flip_valence(patch, rounds=2)
        if flips:
            patch = relax_tangential(patch, geo, 2)
    _count(counts, spacing_edits=edits, flips=flips)
    return patch


def _count(counts: dict, **edits) -> None:
    for name, k in edits.items():
        counts[name] = counts.get(name, 0) + k

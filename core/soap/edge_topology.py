"""The edges of a triangle net and their incidences, as the remeshing's edits need them.

:class:`EdgeTopology` is built once per triangle array; :class:`TopologyCache` keeps the last ones for
whoever runs a sequence of edits (a level's remeshing asks for the topology of an unchanged net many
times).  The cache reuses a topology only for a read-only triangle array: the edits hand theirs out
frozen (``model.state.frozen``; a Patch freezes its arrays too), so an array the cache knows cannot have been edited in place since.
Also here: the sized edge lengths, the edges on a boundary element or a line, and the independent
set that every batched edit acts on.
"""

from __future__ import annotations

import numpy as np

from ..model.mesh import edge_lengths, sorted_order, unique_runs


def has_edge(sorted_keys: np.ndarray, n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each a-b is an edge, given the sorted keys ``min * n + max`` of the edges."""
    k = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
    i = np.minimum(np.searchsorted(sorted_keys, k), len(sorted_keys) - 1)
    return sorted_keys[i] == k


class EdgeTopology:
    """Edges and incidences of a triangle net ``T`` (t, 3) of ``n`` particles.

    ``E`` (e, 2) are the edges (first end < second end) in the order of their ``edge_keys``
    (``first * n + second``, sorted).  Half-edge ``3 f + i`` runs from ``T[f, i]`` to ``T[f, i + 1]``.
    """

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
        self.edge_keys = uk
        self.E = np.stack([uk // n, uk % n], 1)
        self.triangle_edges = inv.reshape(F, 3)  # (t, 3): the edge of half-edge (T[f, i], T[f, i + 1])
        self.first_half_edge = order[start]  # (e,): a half-edge of each edge
        h1 = np.full(len(uk), -1, np.int64)
        two = cnt >= 2
        h1[two] = order[start[two] + 1]
        self.second_half_edge = h1  # (e,): the other one, -1 on the net's boundary
        self.boundary = cnt == 1  # (e,): the edge has one triangle
        # particle -> neighbours CSR (each particle's neighbours in increasing order), with the edge of
        # each entry and whether the particle is the edge's first end
        E0, E1 = self.E[:, 0], self.E[:, 1]
        both, order = sorted_order(np.concatenate([uk, E1 * n + E0]), n * n)
        self.neighbours = both % n
        ne = len(uk)
        self.neighbour_edge = order % max(ne, 1)
        self.at_first_end = order < ne
        self.valence = np.bincount(self.E.ravel(), minlength=n)
        self.neighbour_start = np.concatenate([[0], np.cumsum(self.valence)])  # (n + 1,)
        self.relax_operator = None  # relax.py's spring operator, with the constraint arrays it was made for
        self._vertex_triangles = None

    def vertex_triangles(self) -> tuple[np.ndarray, np.ndarray]:
        """Particle -> triangles CSR: (triangle indices, (n + 1,) starts)."""
        if self._vertex_triangles is None:
            v = self.T.ravel().astype(np.int64)
            _, o = sorted_order(v, self.n)
            start = np.concatenate([[0], np.cumsum(np.bincount(v, minlength=self.n))])
            self._vertex_triangles = (o // 3, start)
        return self._vertex_triangles


class TopologyCache:
    """The topologies of the last two triangle arrays asked about, for the caller that owns it (the
    soap engine, across its remeshing steps).  Only a read-only array is remembered: its identity is
    then its version (a writeable one gets a fresh topology each time)."""

    SIZE = 2

    def __init__(self):
        self._entries: list = []

    def of(self, T: np.ndarray, n: int) -> EdgeTopology:
        frozen = not T.flags.writeable
        if frozen:
            for cached_T, cached_n, topology in self._entries:
                if cached_T is T and cached_n == n:
                    return topology
        topology = EdgeTopology(T, n)
        if frozen:
            self._entries = [(T, n, topology)] + self._entries[:self.SIZE - 1]
        return topology


def sized_lengths(X, E, target) -> np.ndarray:
    """The lengths of the edges ``E``, each in units of the mean target factor of its ends (the patch's
    ``target``, sizing.py); the plain lengths when ``target`` is None (uniform spacing)."""
    lengths = edge_lengths(X, E)
    return lengths if target is None else lengths / (0.5 * (target[E[:, 0]] + target[E[:, 1]]))


def constrained_edges(topology: EdgeTopology, mask, geo) -> tuple[np.ndarray, np.ndarray]:
    """(the element bits both ends of each edge lie on, whether the edge is constrained: on the net's
    boundary (a cell side) or on a line of the surface)."""
    E = topology.E
    common_mask = mask[E[:, 0]] & mask[E[:, 1]]
    return common_mask, topology.boundary | ((common_mask & geo.segment_bits) != 0)


def edge_elements(topology: EdgeTopology, mask, geo) -> np.ndarray:
    """The element (bit index) each constrained edge lies along, -1 for the others."""
    common_mask, constrained = constrained_edges(topology, mask, geo)
    element = np.full(len(topology.E), -1, np.int64)
    for bit in range(geo.face_count + geo.segment_count):      # segment bits win (processed last)
        element[constrained & ((common_mask >> bit) & 1 == 1)] = bit
    return element


def independent_winners(items, priority, n):
    """An independent set of candidate edits: candidate i (row i of ``items``, the particle ids it
    claims, -1 = unused) wins if it has the best (lowest) ``priority`` rank at every particle it claims."""
    k = len(priority)
    rank = np.empty(k, np.int64)
    rank[np.argsort(priority, kind="stable")] = np.arange(k)
    best = np.full(n, k, np.int64)
    flat = items.ravel()
    item_rank = np.repeat(rank, items.shape[1])
    used = flat >= 0
    np.minimum.at(best, flat[used], item_rank[used])
    claimed = np.where(items >= 0, best[np.maximum(items, 0)], rank[:, None])
    return (claimed == rank[:, None]).all(1)

"""A fill-reducing order for the area Hessian: geometric nested dissection.

The Hessian's graph is the net's (a particle's dof couples to its neighbours'), a surface in space, so
a plane through the median of a part's widest extent halves it and the particles on the first side
with a neighbour across the plane separate the halves.  Ordering each half before its separator,
recursively, is George's nested dissection: fill O(n log n) and work O(n^1.5) for a planar graph,
against minimum degree's and COLAMD's larger work on big nets (docs/benchmarks.md).  Every part is
split at once per depth (numpy over all parts, no Python recursion).
"""

from __future__ import annotations

import numpy as np

LEAF = 16  # parts of at most this many vertices are not split (measured: 16-32 give the least work)


def nested_dissection(points: np.ndarray, edges: np.ndarray, leaf: int = LEAF) -> np.ndarray:
    """The order (m,) of the m vertices at ``points`` (m, 3) of the graph with ``edges`` (k, 2):
    the first half of every part before the second, both before the part's separator."""
    m = len(points)
    part = np.zeros(m, np.int64)  # the path of splits so far, one bit per depth
    key = np.zeros(m, np.int64)  # the same path in base 3, digit 2 where a vertex became a separator
    digits = np.zeros(m, np.int64)
    placed = np.zeros(m, bool)  # in a separator
    todo = np.arange(m)  # vertices of the parts still to split, grouped by part
    r, c = edges[:, 0].astype(np.int64), edges[:, 1].astype(np.int64)
    depth = 0
    while len(todo):
        p = part[todo]
        start = np.flatnonzero(np.r_[True, p[1:] != p[:-1]])
        size = np.diff(np.r_[start, len(todo)])
        big = size > leaf
        if not big.any():
            break
        todo = todo[np.repeat(big, size)]
        size = size[big]
        start = np.r_[0, np.cumsum(size)[:-1]]
        xyz = points[todo]
        low = np.minimum.reduceat(xyz, start, axis=0)
        span = np.maximum.reduceat(xyz, start, axis=0) - low
        axis = np.argmax(span, axis=1)
        run = np.repeat(np.arange(len(size)), size)
        ax = axis[run]
        rows = np.arange(len(todo))
        # each part's coordinate along its widest axis in [0, 1), plus the part's index: one sort
        along = (xyz[rows, ax] - low[run, ax]) / (span[run, ax] * (1 + 1e-9) + 1e-300)
        order = np.argsort(run + along, kind="stable")
        rank = np.empty(len(todo), np.int64)
        rank[order] = rows - np.repeat(start, size)
        side = (rank >= np.repeat(size // 2, size)).astype(np.int64)
        part[todo] = 2 * part[todo] + side
        key[todo] = 3 * key[todo] + side
        digits[todo] += 1
        todo = todo[order]
        pr, pc = part[r], part[c]
        cross = pr != pc  # the edges kept lie within one part: these cross this split
        separator = np.where((pr & 1) == 0, r, c)[cross]
        key[separator] += 2 - key[separator] % 3
        placed[separator] = True
        r, c = r[~cross], c[~cross]
        inside = ~(placed[r] | placed[c])
        r, c = r[inside], c[inside]
        todo = todo[~placed[todo]]
        depth += 1
    return np.argsort(key * 3 ** (depth - digits), kind="stable")

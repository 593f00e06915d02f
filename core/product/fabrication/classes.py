"""Standard length classes: the K lengths that put the largest (weighted) share of struts within
a relative tolerance of one of them, exactly, by dynamic programming on the sorted lengths.

A class of nominal length ``L`` accepts the struts in ``[L (1 - T), L (1 + T)]``.  An optimal set
of K such windows can always be slid up until its lowest end touches a strut, so only the windows
starting at a sorted length need be tried: ``best[k][i]``, the largest weight K windows cover
among the lengths from ``i`` on, is the larger of skipping length ``i`` and opening a window at it
(its weight, then ``best[k-1]`` from the first length past the window).  O(K n) after the sort,
one vectorized pass per class.  (Plain k-means minimizes the squared error, not the coverage, and
covers far less: docs/fabrication.md.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LengthClasses:
    nominal: np.ndarray  # (K,) ascending nominal lengths
    covered: float  # the weighted share of lengths within the tolerance of a class
    tolerance: float


def coverage_classes(lengths: np.ndarray, weights: np.ndarray, k: int, tolerance: float) -> LengthClasses:
    """The ``k`` windows of relative half-width ``tolerance`` covering the most weight; each class's
    nominal length is the middle of the lengths its window covers, so all of them stay within the
    tolerance of it (and of no farther class: the nearest class covers at least as much)."""
    order = np.argsort(lengths, kind="stable")
    x, w = np.asarray(lengths, float)[order], np.asarray(weights, float)[order]
    n = len(x)
    ratio = (1.0 + tolerance) / (1.0 - tolerance)
    # the window opened at x[i] reaches x[i] * ratio: it covers x[i:end[i]]
    end = np.searchsorted(x, x * ratio * (1.0 + 1e-15), side="right")
    prefix = np.concatenate([[0.0], np.cumsum(w)])
    cover = prefix[end] - prefix[:n]
    index = np.arange(n + 1)
    best, choice = [np.zeros(n + 1)], []
    for _ in range(k):
        gain = np.append(cover + best[-1][end], 0.0)
        # best[k][i] = max over j >= i of gain[j], a running maximum from the right; it is attained
        # at the first record (a gain above every gain to its right) at or after i
        run = np.maximum.accumulate(gain[::-1])[::-1]
        record = np.append(gain[:-1] > run[1:], True)
        best.append(run)
        choice.append(np.minimum.accumulate(np.where(record, index, n)[::-1])[::-1])
    starts, i = [], 0
    for level in range(k, 0, -1):
        j = int(choice[level - 1][i])
        if j >= n:  # every length is covered already
            break
        starts.append(j)
        i = int(end[j])
    nominal = np.array(sorted(0.5 * (x[j] + x[int(end[j]) - 1]) for j in starts))
    if len(nominal) == 0:  # no weight at all
        nominal = np.array([float(np.median(x))])
    total = float(w.sum())
    return LengthClasses(nominal, float(best[k][0]) / total if total else 0.0, float(tolerance))


def nearest_class(lengths: np.ndarray, nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per length, the class of the nearest nominal length (relative) and the relative deviation."""
    rel = np.asarray(lengths, float)[:, None] / nominal[None, :] - 1.0
    cls = np.argmin(np.abs(rel), axis=1)
    return cls, rel[np.arange(len(cls)), cls]


def weighted_share_within(deviation: np.ndarray, weights: np.ndarray, tolerance: float) -> float:
    return float(weights[np.abs(deviation) <= tolerance].sum() / weights.sum())

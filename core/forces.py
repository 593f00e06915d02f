"""Forces on the particles, each a small object the solver sums (like Kangaroo's goals).

The spring, written as an equation (the product's reading of the seed text, sections 3.2 and 4.1):
for a spring of length ``l``, rest (ideal) length ``L`` and unit vector ``u`` from one end to the
other, each end is pulled towards the other by

    F = s * (l - L) * u,   multiplied by k when the spring is stretched (l > L),

so a compressed spring pushes its ends apart with strength ``s`` and a stretched one pulls with
``k * s``.  An optional spring damper adds ``c * ((v_j - v_i) . u) * u`` from the ends' last moves
(``c = 0`` in the thesis preset, which has no damping).
"""

from __future__ import annotations

import numpy as np

from .state import NetState


def scatter_add(n: int, index: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Sum of ``vectors`` (m, 3) into ``n`` rows by ``index`` (vectorized with bincount)."""
    return np.stack([np.bincount(index, vectors[:, k], minlength=n) for k in range(3)], axis=1)


class SpringForce:
    def __init__(self, stiffness: float, k: float, damping: float = 0.0):
        self.stiffness = float(stiffness)
        self.k = float(k)
        self.damping = float(damping)

    def __call__(self, state: NetState) -> np.ndarray:
        i, j = state.springs[:, 0], state.springs[:, 1]
        d = state.positions[j] - state.positions[i]
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        u = d / length[:, None]
        stretch = length - state.rest_lengths
        magnitude = self.stiffness * stretch * np.where(stretch > 0, self.k, 1.0)
        if self.damping:
            dv = state.velocities[j] - state.velocities[i]
            magnitude = magnitude + self.damping * np.einsum("ij,ij->i", dv, u)
        f = magnitude[:, None] * u
        n = state.particle_count
        return scatter_add(n, np.concatenate([i, j]), np.concatenate([f, -f]))

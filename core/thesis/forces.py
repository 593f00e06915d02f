"""Forces on the particles as goals: small objects with one call shape, combined by the solver.

As Kangaroo's goals, each force is an object ``force(state) -> (n, 3) float64`` that the thesis's
solver sums (thesis.py); the constraints are the cell's exact projections (constraints.py), applied
after every move.  :func:`forces_for` builds the list from the settings, so a new force touches
this module and settings.py only.

The spring, written as an equation (the product's reading of the seed text, sections 3.2 and 4.1):
for a spring of length ``l``, rest (ideal) length ``L`` and unit vector ``u`` from one end to the
other, each end is pulled towards the other by

    F = s * (l - L) * u,   multiplied by k when the spring is stretched (l > L),

so a compressed spring pushes its ends apart with strength ``s`` and a stretched one pulls with
``k * s``.  The spring damper adds ``c * ((v_j - v_i) . u) * u`` from the ends' last moves (a goal
of its own, present when ``damping`` c > 0; the thesis presets have none).
"""

from __future__ import annotations

import numpy as np

from ..model.state import NetState


def scatter_add(n: int, index: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """(n, 3) sums of (m, 3) ``vectors`` into rows ``index`` (vectorized with bincount)."""
    return np.stack([np.bincount(index, vectors[:, k], minlength=n) for k in range(3)], axis=1)


def _spring_frame(state: NetState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ends i, ends j, lengths, unit vectors from i to j) of every spring."""
    i, j = state.springs[:, 0], state.springs[:, 1]
    d = state.positions[j] - state.positions[i]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    return i, j, length, d / length[:, None]


def _pull(state: NetState, i: np.ndarray, j: np.ndarray, magnitude: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Each spring pulls its ends towards each other with ``magnitude`` along ``u``."""
    f = magnitude[:, None] * u
    return scatter_add(state.particle_count, np.concatenate([i, j]), np.concatenate([f, -f]))


class SpringForce:
    """The thesis's spring: ``s (l - L)``, times ``k`` when stretched."""

    def __init__(self, stiffness: float, k: float):
        self.stiffness = float(stiffness)
        self.k = float(k)

    def __call__(self, state: NetState) -> np.ndarray:
        i, j, length, u = _spring_frame(state)
        stretch = length - state.rest_lengths
        return _pull(state, i, j, self.stiffness * stretch * np.where(stretch > 0, self.k, 1.0), u)


class SpringDamper:
    """Damping along each spring: ``c ((v_j - v_i) . u)`` from the ends' last moves."""

    def __init__(self, damping: float):
        self.damping = float(damping)

    def __call__(self, state: NetState) -> np.ndarray:
        i, j, _, u = _spring_frame(state)
        dv = state.velocities[j] - state.velocities[i]
        return _pull(state, i, j, self.damping * np.einsum("ij,ij->i", dv, u), u)


def forces_for(settings) -> list:
    """The goals a thesis-mode growth with these settings sums, each ``force(state) -> (n, 3)``."""
    forces = [SpringForce(settings.stiffness, settings.k)]
    if settings.damping:
        forces.append(SpringDamper(settings.damping))
    return forces

"""Estimates before a growth: how many particles the settings give and how long a strut is.

A disk of near-equilateral triangles with edge h has F = A / ((sqrt(3)/4) h^2) triangles on its area
A and B = P / h edges along its boundary of length P, so by Euler's formula (V - E + F = 1,
2E = 3F + B) V = F/2 + B/2 + 1 particles: the patch of a cell with area A per unit cell (edge 1)
and C copies per unit cell holds about A / C / (sqrt(3)/2 (h/a)^2) + P / (2 h) + 1, with P the
length of the seed's boundary (its chords: a little short where the patch's edges are curved).  The
boundary term is what a coarse net is mostly made of (P-build: 16 estimated, 20 grown).  The mean
edge h is a mode's share of the final ideal length L: the thesis's springs settle at about L
(P-thesis: 77 estimated, 64 grown); the soap mode's remeshing keeps edges between the collapse
threshold (0.65 or 0.7 L in the presets) and 4/3 L and settles at about 0.84 L (P: 2 321 estimated,
2 351 grown; D: 1 921 and 1 914).  Used by the Blender panel and the preset checks; no Blender module
here.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .cells import load_cell

PARTICLE_AREA = math.sqrt(3.0) / 2.0
MEAN_EDGE = {"thesis": 1.0, "soap": 0.84}  # mean spring / L of grown nets (see above)


# Memory per face that Blender needs to render realized geometry (mesh, BVH, shading data), about.
RENDER_BYTES_PER_FACE = 400
FALLBACK_MEMORY = 8 << 30  # where the available memory cannot be read


def available_memory() -> int:
    """Bytes of memory available now (Linux: MemAvailable; elsewhere the free physical pages, or a fallback)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return FALLBACK_MEMORY


def patch_particles(settings) -> int:
    """Estimated particles of the grown patch (the solver's state) at the schedule's last length.

    With ring radii (the thesis's multiple lengths) the shortest spring, twice the smallest radius,
    sets the spacing: an upper bound, so that no setting slips past the particle cap.
    """
    cell = load_cell(settings.cell)
    edge = min(settings.levels()) * MEAN_EDGE[settings.mode]
    if settings.ring_radii:
        edge *= min(1.0, 2 * min(settings.ring_radii))
    patch_area = cell.reference_area / cell.copies_per_unit_cell
    return max(len(cell.seed), int(round(particles_on(patch_area, edge) + seed_boundary(cell) / (2 * edge) + 1)))


def seed_boundary(cell) -> float:
    """The length of the seed net's boundary, in units of a: its edges that only one seed triangle has."""
    triangles = np.asarray(cell.seed_triangles)
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    ends = np.array([p.position for p in cell.seed])[unique[counts == 1]]
    return float(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1).sum())


def particles_on(area: float, edge: float) -> float:
    """About how many particles a net of near-equilateral triangles with mean edge ``edge`` puts on ``area``."""
    return area / (PARTICLE_AREA * edge * edge)


def module_copies(settings) -> int:
    return load_cell(settings.cell).group_order


def strut_length(settings) -> float:
    """The final ideal length L in scene units."""
    return float(min(settings.levels()) * settings.size)


def mean_strut(settings) -> float:
    """The mean spring the grown net is expected to have, in scene units: the mode's share of L."""
    return strut_length(settings) * MEAN_EDGE[settings.mode]


def lattice_particles(settings, counts: tuple[int, int, int]) -> int:
    """Estimated vertices of the lattice of ``counts`` modules (before welding, an upper bound)."""
    return patch_particles(settings) * module_copies(settings) * counts[0] * counts[1] * counts[2]


def lattice_triangles(settings, counts: tuple[int, int, int]) -> int:
    """Estimated triangles of the lattice of ``counts`` modules: a disk of V particles has about 2V."""
    return 2 * lattice_particles(settings, counts)

"""Rings (seed text section 4.3): one ring per joint, in the surface's tangent plane there, its
radius set by the joint's valence *in the module* (a particle on a mirror or a line has more struts
than springs: its valence is that of its star in the welded module, joints.module_stars).

For every neighbour pair (a strut) the overlap ``r_i + r_j - l`` says how far the two rings reach
into each other along the strut, and the two circles interlock when they are linked: the second
crosses the first's plane once inside it and once outside.  As grown they mostly do not
(docs/fabrication.md).  The optimization alternates the ring radii of each class (a weighted
linear least-squares fit of ``r_i + r_j = l + overlap``) and the particles' positions in the surface
(standard_lengths.LengthFit towards the lengths ``r_i + r_j - overlap``), and the shares before and
after are reported as measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .standard_lengths import fit_rounds, solved_part

VALENCE_CLASSES = (6, 5, 4)  # ring class a: valence >= 6, b: 5, c: 4 or less
DEFAULT_RADII = (0.5, 0.3, 0.2)  # thesis 4.3, times the mean strut length
OVERLAP = 0.1  # the aimed overlap r_i + r_j - l, times the mean strut length
SPLICE = 0.1  # rod added to 2 pi r for the splice, times the mean strut length
ROUNDS = 6
WIDE_LOSS = 0.2  # the Cauchy scale for rings: nearly least squares, relative


@dataclass
class RingSet:
    positions: np.ndarray  # (n, 3) the patch as the rings were optimized
    ring_class: np.ndarray  # (n,) per patch particle
    radii: np.ndarray  # (3,) per class
    normals: np.ndarray  # (n, 3) the rings' planes' normals
    splice: float
    figures: dict


def ring_classes(valence: np.ndarray) -> np.ndarray:
    return np.where(valence >= VALENCE_CLASSES[0], 0, np.where(valence == VALENCE_CLASSES[1], 1, 2))


def star_normals(stars) -> np.ndarray:
    """Each star's plane normal (the direction its struts spread least in), the ring's axis."""
    out = np.empty((len(stars), 3))
    for i, s in enumerate(stars):
        out[i] = np.linalg.eigh(s.T @ s)[1][:, 0]
    return out


def linked(ca, na, ra, cb, nb, rb) -> np.ndarray:
    """Whether circles A and B (rows: centre, unit normal, radius) are linked: B meets A's plane in
    two points and exactly one of them lies inside A."""
    e1 = np.cross(nb, np.where(np.abs(nb[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(nb, e1)
    d = np.einsum("ij,ij->i", na, cb - ca)
    p = rb * np.einsum("ij,ij->i", na, e1)
    q = rb * np.einsum("ij,ij->i", na, e2)
    R = np.hypot(p, q)
    meets = R > np.abs(d)
    base = np.arctan2(q, p)
    half = np.arccos(np.clip(-d / np.maximum(R, 1e-300), -1.0, 1.0))
    inside = []
    for theta in (base + half, base - half):
        x = cb + rb[:, None] * (np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2)
        inside.append(np.linalg.norm(x - ca, axis=1) < ra)
    return meets & (inside[0] != inside[1])


def pair_states(positions, springs, ring_class, radii, normals):
    """Per spring (a neighbour pair): its length, the overlap r_i + r_j - l, whether the rings link."""
    i, j = springs[:, 0], springs[:, 1]
    length = np.linalg.norm(positions[j] - positions[i], axis=1)
    r = radii[ring_class]
    return length, r[i] + r[j] - length, linked(positions[i], normals[i], r[i], positions[j], normals[j], r[j])


def pair_figures(positions, springs, weights, ring_class, radii, normals, overlap) -> dict:
    length, o, link = pair_states(positions, springs, ring_class, radii, normals)
    r = radii[ring_class]
    i, j = springs[:, 0], springs[:, 1]
    w = weights / weights.sum()
    aim = r[i] + r[j] - overlap
    return dict(
        overlapping_share=float(w[o > 0].sum()),
        linked_share=float(w[link].sum()),
        overlap_mean=float((w * o).sum()),
        overlap_within_5pct_share=float(w[np.abs(length / aim - 1.0) <= 0.05].sum()),
        length_error_rms=float(np.sqrt((w * (length / aim - 1.0) ** 2).sum())),
    )


def fit_radii(length, springs, ring_class, weights, overlap) -> np.ndarray:
    """Per class the radius: weighted least squares of r_i + r_j = l + overlap."""
    A = np.zeros((len(springs), 3))
    np.add.at(A, (np.arange(len(springs)), ring_class[springs[:, 0]]), 1.0)
    np.add.at(A, (np.arange(len(springs)), ring_class[springs[:, 1]]), 1.0)
    sw = np.sqrt(weights)[:, None]
    used = A.any(axis=0)
    out = np.zeros(3)
    out[used] = np.linalg.lstsq(A[:, used] * sw, (length + overlap) * sw[:, 0], rcond=None)[0]
    return out


def make_rings(kit, radii=DEFAULT_RADII, overlap=OVERLAP, splice=SPLICE, rounds=ROUNDS) -> RingSet:
    """Rings on the grown patch of ``kit``, before and after their optimization."""
    from .joints import module_stars

    state = kit.grown
    S = state.springs
    weights = kit.rationalized.weights
    length0 = np.linalg.norm(state.positions[S[:, 1]] - state.positions[S[:, 0]], axis=1)
    unit = float(np.average(length0, weights=weights))
    stars = module_stars(kit.cell, state.positions, S, state.on_faces, state.on_segments)
    valence = np.array([len(s) for s in stars])
    cls = ring_classes(valence)
    r0 = np.asarray(radii, float) * unit
    normals = star_normals(stars)
    before = pair_figures(state.positions, S, weights, cls, r0, normals, overlap * unit)

    solved = solved_part(state, kit.unfold, kit.size)
    aim = overlap * unit

    def targets(length, _round):  # the radii fitted to the current lengths, then the lengths they ask for
        r = fit_radii(length, S, cls, weights, aim)
        return np.maximum(r[cls[S[:, 0]]] + r[cls[S[:, 1]]] - aim, 0.05 * unit)

    X = fit_rounds(kit.geometry, state, solved, kit.reference, weights, targets, lambda rnd: WIDE_LOSS, rounds, 6)
    length = np.linalg.norm(X[S[:, 1]] - X[S[:, 0]], axis=1)
    r = fit_radii(length, S, cls, weights, aim)
    moved_stars = module_stars(kit.cell, X, S, state.on_faces, state.on_segments)
    moved_normals = star_normals(moved_stars)
    after = pair_figures(X, S, weights, cls, r, moved_normals, aim)
    class_rings = np.bincount(cls[kit.struts.mesh.source[:, 2]], minlength=3)
    figures = dict(
        radii_before=[float(x) for x in r0], radii_after=[float(x) for x in r], overlap_aim=float(overlap * unit),
        splice=float(splice * unit), rings_per_class=[int(c) for c in class_rings],
        rod_per_class=[float(c * (2 * np.pi * rr + splice * unit)) for c, rr in zip(class_rings, r)],
        before=before, after=after,
        patch_valence_differs=int((np.bincount(S.ravel(), minlength=len(valence)) != valence).sum()),
    )
    return RingSet(X, cls, r, moved_normals, float(splice * unit), figures)

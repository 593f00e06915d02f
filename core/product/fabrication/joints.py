"""Joints: every particle is a hub with one socket per strut direction; hubs are grouped into
types up to rotation within an angle tolerance, mirror images apart (they are different parts).

A module joint is a copy of a patch particle's star in the welded module: its springs in every
copy of the patch that the seam map welds at it (a particle on a mirror or a straight line has its
springs and their images; corner b of P gets twelve), mapped by the copy's symmetry operation.  A
copy by an operation with determinant -1 is the star's mirror image.  So the types are found on the 2V stars (each patch particle and its
mirror image) and counted over the module's joints; a joint on the module's boundary is counted
with the neighbouring module's struts (the lattice's joint).

Two stars of one valence are the same type when a rotation takes every strut direction of one to
within the tolerance of a strut of the other: each star is put in its own frame (the normal of its
best-fitting plane along z, the struts in angular order about it), and a candidate rotation is the
best turn about z for each cyclic matching, with the star as it is or turned over (a half-turn
about x).  The deviation found is that of a real rotation, so a joint said to be of a type fits it
within the tolerance (the grouping may split more than the best rotation would).  Types are made
greedily in a fixed order (each star joins the nearest type within the tolerance, else starts one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...model.cells import Cell
from ..symmetry import copy_classes, symmetry_group

JOINT_TOLERANCES_DEG = (1.0, 2.0, 5.0)
DEFAULT_JOINT_TOLERANCE_DEG = 2.0


@dataclass(frozen=True)
class JointTypes:
    tolerance_deg: float
    star_type: np.ndarray  # (2V,) type of patch particle v's star (v) and its mirror image (V + v)
    counts: np.ndarray  # (types,) module joints per type
    valence: np.ndarray  # (types,) struts per joint of the type


def module_stars(cell: Cell, positions: np.ndarray, springs: np.ndarray, on_faces: np.ndarray,
                 on_segments: np.ndarray) -> list[np.ndarray]:
    """Per patch particle the unit directions of its joint's struts in the welded lattice, in the
    patch's frame: the springs of every copy h that the seam map welds to copy 0 (symmetry.copy_classes,
    welded across the module's faces too, so a joint on the module's boundary has the lattice's
    star), turned by h.  Copy h of spring v-w and copy h' of v-w' are one strut when w = w' and
    copies h and h' of w are welded; the own springs come first."""
    group = symmetry_group(cell)
    classes = copy_classes(cell, on_faces, on_segments, periodic=True)
    welded = classes.lowest[classes.code_of]  # (V, G): the lowest copy welded to copy h of v
    n = len(positions)
    ends = np.concatenate([springs, springs[:, ::-1]]).astype(np.int64)  # the strut keys pass 2**31
    d = positions[ends[:, 1]] - positions[ends[:, 0]]
    d /= np.linalg.norm(d, axis=1)[:, None]
    half_edge, h = np.nonzero(welded[ends[:, 0]] == 0)  # the copies h of each spring's start at copy 0's point
    v, w = ends[half_edge, 0], ends[half_edge, 1]
    strut = (v * n + w) * group.order + welded[w, h]
    order = np.lexsort((half_edge, h, v))
    _, first = np.unique(strut[order], return_index=True)
    keep = order[np.sort(first)]  # per joint: copy by copy, each copy's springs in the patch's order
    directions = np.einsum("nij,nj->ni", group.matrices[h[keep], :3, :3], d[half_edge[keep]])
    return np.split(directions, np.cumsum(np.bincount(v[keep], minlength=n))[:-1])


def _canonical(star: np.ndarray) -> np.ndarray:
    """The star in its own frame: its plane's normal along z, struts by angle about it."""
    _, vecs = np.linalg.eigh(star.T @ star)
    frame = vecs[:, [2, 1, 0]]  # largest spread along x, the plane's normal along z
    if np.linalg.det(frame) < 0:
        frame[:, 1] *= -1
    local = star @ frame
    return local[np.argsort(np.arctan2(local[:, 1], local[:, 0]), kind="stable")]


def _angle_signature(star: np.ndarray) -> np.ndarray:
    """The sorted angles between every two struts, in degrees (unchanged by any rotation)."""
    i, j = np.triu_indices(len(star), 1)
    return np.sort(np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", star[i], star[j]), -1.0, 1.0))))


def _candidates(local: np.ndarray) -> np.ndarray:
    """(2k, k, 3): every cyclic order of the star as it is and turned over (half-turn about x)."""
    turned = local * [1.0, -1.0, -1.0]
    turned = turned[np.argsort(np.arctan2(turned[:, 1], turned[:, 0]), kind="stable")]
    k = len(local)
    shifts = (np.arange(k)[:, None] + np.arange(k)[None, :]) % k
    return np.concatenate([local[shifts], turned[shifts]])


def _deviation_deg(reps: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Per representative (r, k, 3), the smallest over candidates (c, k, 3) of the largest strut
    angle after the best rotation about z."""
    a = reps[:, None]  # (r, 1, k, 3)
    b = candidates[None]  # (1, c, k, 3)
    cross_z = (a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]).sum(-1)
    dot_xy = (a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]).sum(-1)
    theta = np.arctan2(cross_z, dot_xy)[..., None]  # (r, c, 1)
    cos, sin = np.cos(theta), np.sin(theta)
    ax = a[..., 0] * cos - a[..., 1] * sin
    ay = a[..., 0] * sin + a[..., 1] * cos
    gap = np.sqrt((ax - b[..., 0]) ** 2 + (ay - b[..., 1]) ** 2 + (a[..., 2] - b[..., 2]) ** 2)
    angle = 2.0 * np.degrees(np.arcsin(np.minimum(gap / 2.0, 1.0)))
    return angle.max(-1).min(-1)


def star_types(stars: list[np.ndarray], tolerance_deg: float, owner: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Greedy types of the stars and their mirror images: (type per star (2V,), valence per type).
    ``owner``: per star, a star it is a rotated copy of (the soap P state's half-turn images): such
    stars take their owner's type without being compared."""
    V = len(stars)
    owner = np.arange(V) if owner is None else np.asarray(owner)
    copied = np.concatenate([owner, owner + V])
    keep = owner == np.arange(V)
    locals_ = [_canonical(s) if k else None for s, k in zip(stars, keep)]
    locals_ += [_canonical(s * [-1.0, 1.0, 1.0]) if k else None for s, k in zip(stars, keep)]
    # a mirror image has the same angles as its star
    signatures = [_angle_signature(s) if k else None for s, k in zip(stars, keep)] * 2
    valence = np.array([len(s) for s in stars] * 2)
    out = np.empty(2 * V, np.int64)
    type_valence = []
    reps: dict[int, list[np.ndarray]] = {}
    rep_signatures: dict[int, list[np.ndarray]] = {}
    ids: dict[int, list[int]] = {}
    for i, local in enumerate(locals_):
        if copied[i] != i:
            continue
        k = int(valence[i])
        group = reps.setdefault(k, [])
        sigs = rep_signatures.setdefault(k, [])
        if group:
            # a rotation that moves no strut by more than tol changes no angle between two struts
            # by more than 2 tol: only the types that pass this are compared strut by strut
            near = np.flatnonzero(np.abs(np.array(sigs) - signatures[i]).max(axis=1) <= 2.0 * tolerance_deg)
            if len(near):
                dev = _deviation_deg(np.array([group[j] for j in near]), _candidates(local))
                best = int(np.argmin(dev))
                if dev[best] <= tolerance_deg:
                    out[i] = ids[k][near[best]]
                    continue
        group.append(local)
        sigs.append(signatures[i])
        ids.setdefault(k, []).append(len(type_valence))
        out[i] = len(type_valence)
        type_valence.append(k)
    copy = copied != np.arange(2 * V)
    out[copy] = out[copied[copy]]
    return out, np.array(type_valence, np.int64)


def joint_types(stars: list[np.ndarray], source: np.ndarray, group_matrices: np.ndarray,
                tolerance_deg: float, owner: np.ndarray | None = None) -> tuple[JointTypes, np.ndarray]:
    """The types at one tolerance and the type of every module joint (``source``: the welded
    mesh's (module, copy, particle) rows; ``owner``: see :func:`star_types`)."""
    star_type, valence = star_types(stars, tolerance_deg, owner)
    mirrored = np.linalg.det(group_matrices[:, :3, :3]) < 0
    _, g, v = source.T
    joint = star_type[v + len(stars) * mirrored[g]]
    counts = np.bincount(joint, minlength=len(valence))
    return JointTypes(float(tolerance_deg), star_type, counts, valence), joint


def type_stars(stars: list[np.ndarray], types: JointTypes) -> list[np.ndarray]:
    """Per type, the star that started it (as it is, or its mirror image)."""
    V = len(stars)
    first = np.full(len(types.valence), -1, np.int64)
    order = np.arange(2 * V)[::-1]
    first[types.star_type[order]] = order  # the lowest index of each type wins
    return [stars[i] if i < V else stars[i - V] * [-1.0, 1.0, 1.0] for i in first.tolist()]


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    return v / np.linalg.norm(v, axis=1)[:, None], f


HUB_SIDES = 8


def hub_solid(star: np.ndarray, diameter: float) -> np.ndarray:
    """A printable hub for one joint type: a core (an icosahedron of radius ``diameter``) and one
    socket per strut, a closed prism of the strut's diameter reaching 2.5 diameters out (each a
    closed, outward-wound shell; a slicer unions them).  Returns (t, 3, 3) triangles."""
    core_v, core_f = _icosahedron()
    shells = [core_v[core_f] * diameter]
    r = 0.5 * diameter
    angle = 2 * np.pi * np.arange(HUB_SIDES) / HUB_SIDES
    for d in star:
        helper = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
        u = np.cross(d, helper)
        u /= np.linalg.norm(u)
        v = np.cross(d, u)
        ring = r * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * v)
        inner, outer = ring, ring + 2.5 * diameter * d
        tris = []
        for k in range(HUB_SIDES):
            k1 = (k + 1) % HUB_SIDES
            tris += [[inner[k], inner[k1], outer[k1]], [inner[k], outer[k1], outer[k]]]
            tris += [[np.zeros(3), inner[k1], inner[k]], [2.5 * diameter * d, outer[k], outer[k1]]]
        shells.append(np.array(tris))
    return np.concatenate(shells)


def write_stl(path, triangles: np.ndarray, name: str) -> None:
    """ASCII STL of (t, 3, 3) triangles (normals from the winding)."""
    from pathlib import Path

    n = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    facet = "facet normal %.6e %.6e %.6e\n outer loop\n" + "  vertex %.9e %.9e %.9e\n" * 3 + " endloop\nendfacet\n"
    body = (facet * len(triangles)) % tuple(np.concatenate([n[:, None], triangles], axis=1).ravel().tolist())
    Path(path).write_text(f"solid {name}\n{body}endsolid {name}\n")

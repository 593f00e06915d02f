"""The module's struts and joints as copies of the patch's springs and particles.

Every module strut is the image of one patch spring under one symmetry operation; a spring on a
mirror is its own image under that mirror, so copies ``g`` and ``g * s`` give the same strut (the
weld joins them) and it stands for half as many module struts (P: 24 instead of 48).  The counts
are taken from the welded module itself, so every seam strut is counted once whatever the cell.

Labels are stable (they depend only on the patch's numbering and the group's order, which are
deterministic): a strut is ``s<spring>.g<copy>.m<module>`` with its lowest copy, a joint
``p<particle>.g<copy>.m<module>`` with the copy the weld kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..symmetry import WeldedMesh, module_flips, symmetry_group


@dataclass(frozen=True)
class ModuleStruts:
    mesh: WeldedMesh
    edges: np.ndarray  # (E, 2) module vertex pairs, i < j, sorted
    spring: np.ndarray  # (E,) the patch spring each module strut is a copy of
    copy: np.ndarray  # (E,) the lowest group element giving it
    module: np.ndarray  # (E,) the lattice module it belongs to (that of its lowest copy)
    weights: np.ndarray  # (S,) module struts per patch spring

    @cached_property
    def strut_labels(self) -> list[str]:
        return labels("s", self.spring, self.copy, self.module)

    @cached_property
    def joint_labels(self) -> list[str]:
        m, g, v = self.mesh.source.T
        return labels("p", v, g, m)


def labels(prefix: str, index: np.ndarray, copy: np.ndarray, module: np.ndarray) -> list[str]:
    fmt = f"{prefix}%05d.g%02d.m%03d\n" * len(index)
    return (fmt % tuple(np.stack([index, copy, module], axis=1).ravel().tolist())).split("\n")[:-1]


def module_struts(cell, state, mesh: WeldedMesh, counts=(1, 1, 1)) -> ModuleStruts:
    """Map the welded ``mesh`` (``symmetry.reflect(cell, state, size, counts)``) back to the
    patch's springs."""
    springs, triangles = state.springs, state.triangles
    group = symmetry_group(cell)
    V, G, t = state.particle_count, group.order, len(triangles)
    modules = np.stack(np.unravel_index(np.arange(int(np.prod(counts))), counts), axis=1).astype(np.int64)
    copies = len(modules) * G
    flip = module_flips(cell, group, state.on_faces, state.on_segments, modules)
    reverse = (group.parity[np.arange(copies) % G] ^ flip[np.arange(copies) // G]).astype(bool)
    # the module vertex of patch vertex v in copy c, read back from the faces reflect wrote
    faces = mesh.faces.reshape(copies, t, 3)
    local = np.where(reverse[:, None, None], faces[:, :, ::-1], faces)
    vertex_of = np.empty((copies, V), np.int64)
    vertex_of[:, triangles.ravel()] = local.reshape(copies, -1)
    a, b = vertex_of[:, springs[:, 0]], vertex_of[:, springs[:, 1]]
    n = len(mesh.vertices)
    # sorting by (module edge, copy) puts each strut's lowest copy first in its run
    key = (np.minimum(a, b) * n + np.maximum(a, b)).ravel()
    order = np.lexsort((np.repeat(np.arange(copies), len(springs)), key))
    first = np.ones(len(order), bool)
    first[1:] = key[order[1:]] != key[order[:-1]]
    pick = order[first]
    c, s = np.divmod(pick, len(springs))
    edges = np.stack([key[pick] // n, key[pick] % n], axis=1)
    return ModuleStruts(mesh, edges, s, c % G, c // G, np.bincount(s, minlength=len(springs)))

"""Adaptive remeshing of a patch (Botsch & Kobbelt 2004), batched: every step acts on an independent set.

A pass at target edge length ``L``: split every edge longer than ``split_factor * L`` (the
remeshing's ``split_threshold``; red/green refinement, all at once), collapse edges shorter than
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

The edits live by job: split.py (split_long), collapse.py (collapse_short), flip.py (flip_valence,
flip_length), relax.py (relax_tangential), on edge_topology.py's edges and independent sets; this module
combines them into passes and a level's steps.  Each edit takes a :class:`~..model.state.Patch` and
returns a new one, whose new triangle and constraint arrays are read-only; inside, ``X`` (n, 3) are its positions, ``T``
(t, 3) its triangles, ``kind``/``constraint`` the particles' constraints (cells.py) and ``mask`` the
combined element bit mask of shape.ElementGeometry.  The caller owns the :class:`TopologyCache` the
edits share (the soap engine keeps one across its remeshing steps).
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np

from ..model.settings import Remeshing
from ..model.state import Patch
from .collapse import collapse_short
from .edge_topology import TopologyCache, edge_elements, sized_lengths
from .flip import flip_length, flip_valence
from .relax import relax_tangential
from .sizing import sizing_of
from .split import split_long


def boundary_counts(X, topology, mask, geo, L, target=None) -> tuple[np.ndarray, np.ndarray]:
    """Per constrained curve (boundary side / line): choose the edge count
    round(length / L) (lengths sized by the particles' ``target`` factors); return edge flags to split
    (longest first) and to collapse (shortest first) so that the count moves to it."""
    E = topology.E
    l = sized_lengths(X, E, target)
    element = edge_elements(topology, mask, geo)
    split = np.zeros(len(E), bool)
    collapse = np.zeros(len(E), bool)
    for bit in np.unique(element[element >= 0]):
        idx = np.nonzero(element == bit)[0]
        count = len(idx)
        wanted = max(1, int(np.rint(l[idx].sum() / L)))
        by_length = idx[np.argsort(l[idx])]
        if wanted > count:
            split[by_length[::-1][:min(wanted - count, count)]] = True
        elif wanted < count:
            collapse[by_length[:count - wanted]] = True
    return split, collapse


def _max_edge(patch: Patch, topologies: TopologyCache) -> float:
    """The longest edge (sized by the patch's target factors)."""
    X, T = patch.positions, patch.triangles
    if patch.target is not None:
        return float(sized_lengths(X, topologies.of(T, len(X)).E, patch.target).max())
    P = np.take(X, T, axis=0)
    return np.sqrt(max(((P[:, 1] - P[:, 0]) ** 2).sum(1).max(), ((P[:, 2] - P[:, 1]) ** 2).sum(1).max(),
                       ((P[:, 0] - P[:, 2]) ** 2).sum(1).max()))


def mean_edge_length(patch: Patch, topologies: TopologyCache) -> float:
    """The mean edge length (sized by the patch's target factors)."""
    X = patch.positions
    return float(sized_lengths(X, topologies.of(patch.triangles, len(X)).E, patch.target).mean())


def even_out_spacing(patch: Patch, geo, rounds: int, band: float, topologies: TopologyCache,
                     relax_iterations: int = 3) -> tuple[Patch, int]:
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
        patch, splits = split_long(patch, geo, band * mean_edge_length(patch, topologies), topologies=topologies)
        patch = relax_tangential(patch, geo, relax_iterations, topologies)
        mean = mean_edge_length(patch, topologies)
        patch, collapses = collapse_short(patch, geo, (2 - band) * mean, band * mean, rounds=2, topologies=topologies)
        patch = relax_tangential(patch, geo, relax_iterations, topologies)
        patch, flips = flip_length(patch, rounds=2, margin=0.02, cos_min=0.3, topologies=topologies)
        edits += splits + collapses + flips
    return patch, edits


def remesh_stages(remeshing: Remeshing, L: float, spacing_rounds: int, final_relax: int, topologies: TopologyCache,
                  subdivided: bool = False, grid: bool = False) -> list:
    """A level's remeshing as steps ``step(patch, geo, counts) -> patch`` that a solver may run as
    separate iterations (each leaves a valid net): per pass (``remesh_passes``) the Botsch-Kobbelt
    :func:`refine_pass` at target length ``L`` and its :func:`settle_pass` (two steps: a live tick
    holds one of them), or where the level is ``subdivided`` one :func:`subdivide` instead of the
    passes; then ``spacing_rounds`` :func:`spacing_round` rounds, then ``final_relax`` tangential
    relaxations when asked.  A ``grid`` level is one step, the net rebuilt as a curvature-line grid
    (curvature_grid.py), and nothing else: any relaxation would move it off the grid.  The steps
    share the caller's ``topologies``."""
    if grid:
        from .curvature_grid import rebuild_as_grid

        return [partial(rebuild_as_grid, L=L)]
    refine = [partial(subdivide, topologies=topologies)] if subdivided else [
        partial(refine_pass, L=L, remeshing=remeshing, topologies=topologies),
        partial(settle_pass, remeshing=remeshing, topologies=topologies)]
    spacing = [partial(spacing_round, remeshing=remeshing, last=k == spacing_rounds - 1, topologies=topologies)
               for k in range(spacing_rounds)]
    stages = (refine + spacing) * (1 if subdivided else remeshing.remesh_passes)
    if final_relax:
        stages.append(lambda patch, geo, counts: relax_tangential(patch, geo, final_relax, topologies))
    return stages


def subdivide(patch: Patch, geo, counts: dict, topologies: TopologyCache) -> Patch:
    """Midpoint subdivision: every edge split once (each triangle into four), the midpoints lifted to
    the edge's curvature and projected onto their elements (:func:`split_long`).  The net at half the
    length with the same triangle shapes, so the same spacing figures, at a fraction of a remeshing
    pass's cost."""
    patch, splits = split_long(patch, geo, 0.0, topologies=topologies)  # every edge is longer than 0
    _count(counts, splits=splits, collapses=0, flips=0, spacing_edits=0)
    return patch


def remesh_pass(patch: Patch, geo, L: float, remeshing: Remeshing, spacing_rounds: int, counts: dict | None = None,
                topologies: TopologyCache | None = None) -> Patch:
    """One whole pass: :func:`refine_pass` and :func:`settle_pass`, then ``spacing_rounds`` rounds of
    :func:`spacing_round` (sharing ``topologies``, a new cache if None)."""
    counts = {} if counts is None else counts
    topologies = topologies or TopologyCache()
    patch = settle_pass(refine_pass(patch, geo, counts, L, remeshing, topologies), geo, counts, remeshing, topologies)
    for k in range(spacing_rounds):
        patch = spacing_round(patch, geo, counts, remeshing, k == spacing_rounds - 1, topologies)
    return patch


# collapse rounds of a sized refine pass: the factors change from level to level, and with one round
# the last level (which has no spacing rounds) keeps fewer particles than the levels before it had
# after theirs, so the area error's ratio per halving drifts (the batwing: 5.0 with one round, 4.0-4.1
# with two)
SIZED_COLLAPSE_ROUNDS = 2


def refine_pass(patch: Patch, geo, counts: dict, L: float, remeshing: Remeshing, topologies: TopologyCache) -> Patch:
    """The edits of a Botsch-Kobbelt pass at target edge length ``L`` with the remeshing's
    ``split_threshold`` and ``collapse_threshold`` (the valence flips and the relaxation follow in
    :func:`settle_pass`); ``counts`` gets the edit counts added."""
    split_factor, collapse_factor = remeshing.split_threshold, remeshing.collapse_threshold
    patch = sized_patch(patch, geo, remeshing, topologies)
    splits = 0
    while True:
        patch, k = split_long(patch, geo, split_factor * L, topologies=topologies)
        splits += k
        if k == 0 or _max_edge(patch, topologies) <= split_factor * L:
            break
    # a sized net also follows its new factors here (collapses are an independent set per round)
    patch, collapses = collapse_short(patch, geo, collapse_factor * L, split_factor * L,
                                      rounds=1 if patch.target is None else SIZED_COLLAPSE_ROUNDS,
                                      topologies=topologies)

    def counts_of(X, topology, mask, target):
        inner = sized_lengths(X, topology.E, target)[edge_elements(topology, mask, geo) < 0]
        return boundary_counts(X, topology, mask, geo, inner.mean() if len(inner) >= 10 else L, target)

    # boundary sides and lines: as many edges as the interior spacing asks for
    patch, k = split_long(patch, geo, 0, topologies=topologies,
                          select=lambda X, topology, mask, target: counts_of(X, topology, mask, target)[0])
    splits += k
    patch, k = collapse_short(patch, geo, 0, split_factor * L, rounds=4,  # an independent set per round
                              select=lambda X, topology, mask, target: counts_of(X, topology, mask, target)[1],
                              topologies=topologies)
    collapses += k
    _count(counts, splits=splits, collapses=collapses, spacing_edits=0)
    return patch


def settle_pass(patch: Patch, geo, counts: dict, remeshing: Remeshing, topologies: TopologyCache) -> Patch:
    """The rest of a Botsch-Kobbelt pass: valence flips and ``relax_iterations`` tangential relaxations."""
    patch, flips = flip_valence(patch, topologies=topologies)
    _count(counts, flips=flips)
    return relax_tangential(patch, geo, remeshing.relax_iterations, topologies)


def sized_patch(patch: Patch, geo, remeshing: Remeshing, topologies: TopologyCache) -> Patch:
    """The patch with the target factors of the remeshing's sizing (sizing.py) for its present shape
    (None: uniform spacing).  Taken at the start of each level, from the net the last level converged
    to, and carried through the level's edits: factors taken again after every edit would follow
    the noise of unsolved particles (it raises the curvature estimate, so smaller targets, more
    splits and more noise: the net grows round by round and makes slivers)."""
    sizing = sizing_of(remeshing)
    if sizing is None:
        return patch if patch.target is None else replace(patch, target=None)
    X = patch.positions
    on_mirror = (patch.mask & geo.mirror_bits) != 0
    return replace(patch, target=sizing.factors(X, topologies.of(patch.triangles, len(X)), on_mirror))


def spacing_round(patch: Patch, geo, counts: dict, remeshing: Remeshing, last: bool, topologies: TopologyCache) -> Patch:
    """One round of :func:`even_out_spacing` (band ``spacing_band``); after the ``last`` one, valence
    flips once more: the length flips can leave a particle of too low a valence (a needle triangle
    at a sharp corner) that relaxation cannot open.  A net of the seed's few triangles is left as it is."""
    if len(patch.positions) <= 30:
        return patch
    patch, edits = even_out_spacing(patch, geo, 1, remeshing.spacing_band, topologies)
    flips = 0
    if last:
        patch, flips = flip_valence(patch, rounds=2, topologies=topologies)
        if flips:
            patch = relax_tangential(patch, geo, 2, topologies)
    _count(counts, spacing_edits=edits, flips=flips)
    return patch


def _count(counts: dict, **edits) -> None:
    for name, k in edits.items():
        counts[name] = counts.get(name, 0) + k

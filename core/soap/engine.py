"""The soap mode: the true minimal surface, grown from the seed with a falling edge length.

Each level starts with an adaptive remeshing pass at its target length L (remesh.py: split, collapse,
flip, tangential relaxation: the springs' job, evening out the spacing without changing the shape),
then Newton steps on the area (shape.py) move the particles along their shape directions only.
Coarse levels take ``newton_per_level`` steps; the last level first relaxes the spacing for
``final_relax_iterations`` more iterations (cheaper than a spacing round there) and then
iterates until the run's own criterion holds:

- the relative change of the patch area over the last ``area_window`` iterations <= 1e-10,
- the area's derivative along every particle's shape direction <= 1e-8 A/a (A the patch area),
- the largest particle move of the last iteration <= 1e-9 a,

or until ``level_step_cap`` iterations, after which ``converged`` is false.  The reference area is
never looked at.  A level's first iteration is its remeshing pass; each after it is one Newton
step, or the final check.  (So a live tick -- as many iterations as fit its time budget -- is never
a remeshing pass and a Newton step at once.)

The area window is a few Newton iterations, not the hundred an explicit solver, whose area creeps,
needs: a Newton step from a gradient of at most 1e-8 A/a changes the area
by about the square of that, so once the gradient and move criteria hold, the area change over two
steps (one of them on a reused factorization) is already at rounding level, and 98 more would only
repeat it (tests: the larger of 100 and ten times the iterations after convergence change the area by
<= 1e-10).  ``report.json``'s ``convergence_criterion`` states the window used.

The spacing rounds (remesh.even_out_spacing) run at every level with more than a few particles:
``spacing_rounds`` before the last level (the defects they make are inherited by every finer level,
and cost little there) and ``final_spacing_rounds`` in the last level's pass (a round there costs more
than the rest of the level's remeshing).  Each preset's values: docs/settings.md.

The last ``subdivided_levels`` levels refine instead by midpoint subdivision
(remesh.subdivide), as Surface Evolver's ``r`` does: every edge of the level before is split once, so
the net keeps its triangles' shapes and spacing at half the length, and the level's Newton steps start
from it at a fraction of a remeshing pass's cost.  Each such level must halve L (settings check it).

Where the cell says the patch is made of two halves exchanged by the half-turn about a line of the
surface (P: b-c), only one half is solved, with that line as a boundary of sliding particles, and
the state is the unfolded whole patch: the half-turn symmetry is then exact, and the whole patch's
b-c is an interior feature line whose springs stay on it.  The line holds the patch away from the
unstable "swelling" mode of an all-mirror patch (docs/cells.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.cells import FACE, SEGMENT, element_permutations, half_turn_matrix
from ..model.engine import UNIT, Event
from ..model.errors import SolverDiverged, TopologyError
from ..model.mesh import edges_of
from .edge_topology import TopologyCache
from .shape import AreaNewton, ElementGeometry, newton_step
from ..model.state import NetState, Patch, frozen, same_array, seed_state
from ..model.disk import check_disk

AREA_TOLERANCE = 1e-10
GRADIENT_TOLERANCE = 1e-8  # times A/a
MOVE_TOLERANCE = 1e-9  # times a


def permute_bits(mask: np.ndarray, permutation: np.ndarray) -> np.ndarray:
    out = np.zeros_like(mask)
    for src, dst in enumerate(permutation):
        out |= ((mask >> src) & 1) << int(dst)
    return out


class HalfTurnUnfold:
    """The whole patch from one half: its particles, then the images of those off the line."""

    def __init__(self, cell, geometry: ElementGeometry):
        line = cell.half_turn_line
        p0, p1 = cell.segment_ends[line]
        self.matrix = half_turn_matrix(p0, p1 - p0)
        self.rotation = self.matrix[:3, :3]
        self.shift = self.matrix[:3, 3]  # in units of a, as the engine's net
        self.faces, self.segments = element_permutations(cell, self.matrix)
        self.line_bit = 1 << (geometry.face_count + line)
        self.geometry = geometry
        self.topology = None

    def build(self, T, kind, cid, mask):
        """The unfolded topology and constraints (once per topology of the half)."""
        n = len(kind)
        image = np.flatnonzero((mask & self.line_bit) == 0)
        remap = np.arange(n)
        remap[image] = n + np.arange(len(image))
        k, c = kind[image].copy(), cid[image].copy()
        c[k == FACE] = self.faces[c[k == FACE]]
        c[k == SEGMENT] = self.segments[c[k == SEGMENT]]
        geo = self.geometry
        on_faces, on_segments = geo.split_mask(mask[image])
        image_mask = geo.combined_mask(permute_bits(on_faces, self.faces), permute_bits(on_segments, self.segments))
        # the image of a counter-clockwise triangle is clockwise: reversed
        triangles = np.concatenate([T, remap[T][:, ::-1]]).astype(np.int32)
        # read-only: the published nets share these arrays, the projection plan keys on them
        self.topology = {name: frozen(array) for name, array in (
            ("image", image), ("kind", np.concatenate([kind, k])), ("cid", np.concatenate([cid, c])),
            ("mask", np.concatenate([mask, image_mask])), ("triangles", triangles), ("springs", edges_of(triangles)))}
        return self.topology

    def positions(self, X: np.ndarray) -> np.ndarray:
        top = self.topology
        images = np.take(X, top["image"], axis=0) @ self.rotation.T + self.shift
        whole = np.concatenate([X, images])
        return self.geometry.project(whole, top["kind"], top["cid"])


@dataclass(frozen=True)
class SoapRunState:
    """The soap engine's run state: the solver's progress and the remeshing's target factors."""

    converged: bool  # the last check found the run's criterion met
    since_factor: int  # Newton steps since the solver was reset (one refactors every refactor_every)
    last_move: float  # the largest particle move of the last Newton step (inf before the first)
    mean_edge: float  # the mean edge the Newton's trust region was sized by (0 before the first)
    areas: tuple  # the solved part's area after each Newton step of the final level (the area window)
    target: np.ndarray | None  # (n,) the solved part's target length factors (sizing.py), or None
    factor_positions: np.ndarray | None  # (n, 3) where the last factorization was taken, or None

    def to_array(self) -> np.ndarray:
        """[converged, since_factor, last_move, mean_edge, len(areas), len(target), *areas, *target,
        has factor_positions, *factor_positions]: the stored layout of snapshots written before these
        fields had names (tests/test_engines.py resumes one)."""
        target = np.empty(0) if self.target is None else self.target
        fp = self.factor_positions
        head = [float(self.converged), float(self.since_factor), self.last_move, self.mean_edge,
                float(len(self.areas)), float(len(target))]
        return np.concatenate([head, self.areas, target, [float(fp is not None)],
                               np.empty(0) if fp is None else fp.ravel()]).astype(np.float64)

    @classmethod
    def from_array(cls, values: np.ndarray) -> "SoapRunState":
        v = np.asarray(values, np.float64)
        k, t = int(v[4]), int(v[5])
        has_factor = bool(v[6 + k + t])
        return cls(converged=bool(v[0]), since_factor=int(v[1]), last_move=float(v[2]), mean_edge=float(v[3]),
                   areas=tuple(float(a) for a in v[6:6 + k]), target=v[6 + k:6 + k + t].copy() if t else None,
                   factor_positions=v[7 + k + t:].reshape(-1, 3).copy() if has_factor else None)


# what the solver reads of a net (the simulation rescales the rest lengths at a level's end)
SOLVED_ARRAYS = ("positions", "kind", "constraint", "on_faces", "on_segments", "triangles", "springs")


class SoapEngine:
    run_state_type = SoapRunState

    def __init__(self, sim):
        self.geometry = ElementGeometry(sim.cell, sim.unit_constraints)
        self.unfold = HalfTurnUnfold(sim.cell, self.geometry) if sim.cell.half_turn_line >= 0 else None
        self.patch: Patch | None = None  # the part that is solved
        self.published = None
        self._reset_solver()
        self._index_of = (None, None)  # (positions, Hessian index) of the last net asked about
        self.converged = False
        self.last_counts = {}
        self.restored_target = None  # the remeshing's target factors of a resumed snapshot (sizing.py)
        self.topologies = TopologyCache()  # the remeshing's topologies, shared by its steps

    def _reset_solver(self):
        self.newton = None
        self.mean_edge = 0.0
        self.since_factor = 0
        self.factor_positions = None
        self.last_move = np.inf
        self.areas = []

    # --- the net ---------------------------------------------------------------------------
    def seed_state(self, sim) -> NetState:
        cell = sim.cell
        seed = seed_state(cell, UNIT, hold_feature_line=True, rest_length=sim.levels[0])
        T = seed.triangles
        if self.unfold is not None:
            T = cell.half_seed_triangles
        keep = np.zeros(seed.particle_count, bool)
        keep[T.ravel()] = True
        mask = self.geometry.combined_mask(seed.on_faces, seed.on_segments)
        self.patch = Patch(seed.positions, T, seed.kind, seed.constraint, mask).kept(keep)
        self._topology_changed()
        return self.publish(sim.levels[0])

    def _topology_changed(self, keep_progress: bool = False):
        """Rebuild what depends on the topology; ``keep_progress`` keeps the solver's figures (the
        mean edge, the factorization's age and positions, the last move and areas): the net is the
        one they were recorded on (a resumed snapshot)."""
        p = self.patch
        if self.unfold is not None:
            self.whole = self.unfold.build(p.triangles, p.kind, p.constraint, p.mask)
        else:
            self.whole = dict(kind=p.kind, cid=p.constraint, mask=p.mask, triangles=p.triangles,
                              springs=frozen(edges_of(p.triangles)))
        if keep_progress:
            self.newton = None
        else:
            self._reset_solver()
        self.published = None

    def publish(self, rest_length: float) -> NetState:
        """The whole patch as the simulation's state, springs at ``rest_length``."""
        X = self.patch.positions
        positions = self.unfold.positions(X) if self.unfold is not None else X.copy()
        if self.unfold is not None:
            # the solved half goes on from the published rows (projected once more), as a run
            # resumed from a snapshot of this state does: both repeat each other bit for bit
            self.patch = self.patch.with_positions(positions[:len(X)].copy())
        w = self.whole
        old = self.published
        same = old is not None and len(old.positions) == len(positions)
        on_faces, on_segments = self.geometry.split_mask(w["mask"])
        state = NetState(
            positions=positions,
            velocities=positions - old.positions if same else np.zeros_like(positions),
            kind=w["kind"], constraint=w["cid"], on_faces=on_faces, on_segments=on_segments,
            triangles=w["triangles"], springs=w["springs"],
            rest_lengths=np.full(len(w["springs"]), rest_length))
        self.published = state
        return state

    def is_published(self, net: NetState) -> bool:
        """Whether ``net`` is the net this engine last published, up to what the solver never reads."""
        old = self.published
        return old is not None and all(same_array(getattr(old, name), getattr(net, name)) for name in SOLVED_ARRAYS)

    def adopt(self, state: NetState) -> None:
        """Take the solved part back from a state set from outside (a resumed snapshot)."""
        mask = self.geometry.combined_mask(state.on_faces, state.on_segments)
        T = state.triangles
        if self.unfold is not None:
            T = T[: len(T) // 2]
        n = int(T.max()) + 1
        target = self.restored_target if self.restored_target is not None and len(self.restored_target) == n else None
        self.patch = Patch(state.positions[:n].copy(), T.copy(), state.kind[:n].copy(), state.constraint[:n].copy(),
                           mask[:n].copy(), target)
        self.restored_target = None
        self._topology_changed(keep_progress=True)
        self.published = state

    # --- one iteration ---------------------------------------------------------------------
    def remesh_stages(self, sim) -> list:
        """The steps of the current level's remeshing (remesh.remesh_stages), one iteration each."""
        from .remesh import remesh_stages

        s = sim.settings
        last = len(sim.levels) - 1
        if sim.level > last:  # polishing after the growth finished: no remeshing
            return []
        final = sim.level == last
        return remesh_stages(s.remeshing, sim.level_length, s.final_spacing_rounds if final else s.spacing_rounds,
                             s.final_relax_iterations if final else 0, self.topologies,
                             subdivided=0 < sim.level and last - sim.level < s.subdivided_levels,
                             grid=0 < sim.level and last - sim.level < s.curvature_grid_levels)

    def iterate(self, sim) -> tuple[NetState, Event]:
        """A level's first iterations are its remeshing steps (one each: a live tick is never more than
        a remeshing step or a Newton step); each after them is a Newton step, or the final check."""
        if not self.is_published(sim.net):
            self.adopt(sim.net)
        s = sim.settings
        last = len(sim.levels) - 1
        final = sim.level >= last
        stages = self.remesh_stages(sim)
        if sim.level_iteration < len(stages):
            if sim.level_iteration == 0:
                self.last_counts = {}
            patch = stages[sim.level_iteration](self.patch, self.geometry, self.last_counts)
            before = (self.patch, self.whole, self.published)
            self.patch = patch
            self._topology_changed()
            try:  # the whole patch: a fault in the solved half shows in it (its image doubles it)
                state = self.publish(sim.level_length)
                check_disk(sim.cell, state, UNIT, chart=False)
            except TopologyError:  # keep the last good net, as a diverging solver does
                self.patch, self.whole, self.published = before
                self._reset_solver()
                raise
            return state, Event.CHECKED
        X, T, kind, cid = self.patch.positions, self.patch.triangles, self.patch.kind, self.patch.constraint
        if self.newton is None:
            e = X[T[:, [1, 2, 0]]] - X[T]
            if not self.mean_edge:
                self.mean_edge = float(np.sqrt(np.einsum("fkj,fkj->fk", e, e)).mean())
            self.newton = AreaNewton(self.geometry, T, kind, cid, self.mean_edge)
        refactor = self.since_factor % s.refactor_every == 0
        if not refactor and self.newton.lu is None:
            # resumed between refactorizations: rebuild the factorization the straight run reuses
            fp = self.factor_positions
            self.newton.factor(self.newton.hessian(self.newton.gradient(fp)[3]), fp)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # checked below
            area, g, d, terms = self.newton.gradient(X)
            gmax = float(np.abs(g).max()) if self.newton.m else 0.0
            whole_area = 2 * area if self.unfold is not None else area
            areas = self.areas
            if final:
                areas = (self.areas + [area])[-(s.area_window + 1):]
                met = self._criterion_met(areas, whole_area, gmax, s.area_window)
                if sim.level > last:  # polishing after the growth finished: step on, and say if it still holds
                    self.converged = met
                elif met:
                    self.areas = areas
                    self.converged = True
                    return self.published, Event.LEVEL_ENDED
            # the Hessian only once the criterion says a step is taken
            values = self.newton.hessian(terms) if refactor else None
            descent = sim.level < len(sim.levels) - s.saddle_levels
            new, move = newton_step(self.newton, X, area, g, d, values, descent=descent)
        if not (np.isfinite(new).all() and np.isfinite(move)) or move > UNIT:
            self.newton.lu = None
            raise SolverDiverged(f"the solver diverged at iteration {sim.iteration}")
        if refactor:
            self.factor_positions = X
        self.areas = areas
        self.since_factor += 1
        self.last_move = move
        self.patch = self.patch.with_positions(new)
        state = self.publish(sim.level_length)
        newton_steps = sim.level_iteration - len(stages) + 1  # this one included
        if sim.level < last:
            if newton_steps >= s.newton_per_level:
                return state, Event.LEVEL_ENDED
        elif sim.level == last:
            self.converged = False
            if newton_steps >= s.level_step_cap:
                return state, Event.LEVEL_ENDED
        return state, Event.ITERATED

    def _criterion_met(self, areas, whole_area, gmax, window) -> bool:
        if len(areas) <= window:
            return False
        change = abs(areas[-1] - areas[-1 - window]) / abs(areas[-1])
        # in units of a: the gradient's scale A/a is the area, a move's scale a is UNIT
        return (change <= AREA_TOLERANCE and gmax <= GRADIENT_TOLERANCE * whole_area
                and self.last_move <= MOVE_TOLERANCE * UNIT)

    # --- snapshots and figures -------------------------------------------------------------
    def run_state(self) -> SoapRunState:
        # a resumed run's target factors wait in restored_target until its net is adopted
        target = self.restored_target if self.restored_target is not None else self.patch.target
        return SoapRunState(converged=self.converged, since_factor=self.since_factor, last_move=self.last_move,
                            mean_edge=self.mean_edge, areas=tuple(self.areas), target=target,
                            factor_positions=self.factor_positions)

    def restore(self, run_state: SoapRunState) -> None:
        r = run_state
        self.converged, self.since_factor, self.last_move, self.mean_edge = (
            r.converged, r.since_factor, r.last_move, r.mean_edge)
        self.areas = list(r.areas)
        target = r.target
        valid = target is not None and np.isfinite(target).all() and (target > 0).all()
        self.restored_target = target.copy() if valid else None
        self.factor_positions = None if r.factor_positions is None else frozen(r.factor_positions.copy())
        self.newton = None
        self.published = None  # the next iteration adopts the resumed state

    def half_turn_unfold(self, net: NetState) -> HalfTurnUnfold | None:
        if self.unfold is None:
            return None
        if not self.is_published(net):
            self.adopt(net)
        return self.unfold

    def metrics(self, sim) -> dict:
        s = sim.settings
        return {
            "converged": bool(self.converged),
            "convergence_criterion": (
                f"relative patch-area change over the last {s.area_window} Newton iterations (area_window: "
                f"Newton converges in 3-4 iterations, a longer plateau would only repeat the last one) "
                f"<= {AREA_TOLERANCE:g}, "
                f"max |area gradient along the shape directions| <= {GRADIENT_TOLERANCE:g}*A/a, "
                f"max particle move <= {MOVE_TOLERANCE:g}*a; else stopped by level_step_cap = {s.level_step_cap}"),
            "solved_part": "half patch, unfolded by the half-turn about the feature line" if self.unfold is not None
            else "whole patch",
            "last_remesh_counts": dict(self.last_counts),
            "hessian_index": self.hessian_index() if sim.finished else None,
            "hessian_index_note": "negative eigenvalues of the area Hessian in the shape directions of the solved "
                                  "part, the feature line held (LDL^T inertia); 0 at a stable minimum, 1 at an "
                                  "index-1 saddle",
        }

    def hessian_index(self) -> int | None:
        """The area Hessian's number of negative eigenvalues on the solved part (its feature line held),
        once per net; None where it cannot be counted (a large net whose factorization pivoted)."""
        p = self.patch
        X, T, kind, cid = p.positions, p.triangles, p.kind, p.constraint
        if not same_array(self._index_of[0], X):
            e = X[T[:, [1, 2, 0]]] - X[T]
            newton = AreaNewton(self.geometry, T, kind, cid, float(np.sqrt(np.einsum("fkj,fkj->fk", e, e)).mean()))
            try:
                index = newton.negative_eigenvalues(newton.hessian(newton.gradient(X)[3]), X)
            except ArithmeticError:  # a large net whose factorization pivoted: the index is not known
                index = None
            self._index_of = (X, index)
        return self._index_of[1]

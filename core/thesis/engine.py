"""The thesis's growth: springs settle the net, a pass adds and removes particles, L falls.

Seed text sections 3.1, 3.6 and 4: a spring longer than ``split_threshold * L`` gets a new particle
at its middle, with the constraint of the face or segment it lies on; a spring shorter than
``collapse_threshold * L`` loses one of its particles (never a fixed one; a boundary one only when
the boundary stays covered).  Then the projected Delaunay joins the particles again.

One iteration: every force is summed, each particle moves by ``dt`` times its force (``v = F dt``,
``x <- x + v``: no mass or acceleration), then every constraint is projected exactly.  Every
``topology_every`` iterations the growth pass runs.  A level ends when a pass changes nothing and
no particle moved more than ``settle_tolerance * L`` in the last iteration, or after
``level_step_cap`` iterations; then the ideal length drops to the next level's.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..model.cells import FACE, FREE, Cell
from ..model.constraints import CellConstraints
from ..model.engine import UNIT, Event
from ..model.errors import SolverDiverged
from .forces import forces_for
from ..model.state import NetState, element_masks, seed_state
from ..model.disk import boundary_spring_mask, check_disk, spring_lengths
from .topology import delaunay_patch, improve_thin_triangles, keep_particles, removable_end, split_constraints

# New free particles are offset from the spring's middle by this fraction of its length in the
# base plane, so projected particles are never exactly cocircular (a Delaunay tie).
SPLIT_JITTER = 0.01


def retriangulate(cell: Cell, state: NetState, ideal_length: float, ring_radii: tuple, size: float) -> NetState:
    """The thesis's topology: Delaunay in the cell's chart and the patch rules (topology.py), checked."""
    tris, used = delaunay_patch(cell, state, size)
    tris = improve_thin_triangles(cell, state.positions, tris, size)
    new = keep_particles(state, used, tris)
    new = replace(new, rest_lengths=spring_rest_lengths(new, ideal_length, ring_radii))
    check_disk(cell, new, size)
    return new


def spring_rest_lengths(state: NetState, ideal_length: float, ring_radii: tuple) -> np.ndarray:
    """Each spring's ideal length: ``L``, or with ring radii (seed text 4.3) the sum of its ends' radii.

    With radii R_a >= R_b >= R_c (fractions of L; the thesis: 0.5, 0.3, 0.2) a particle of valence 6
    or more carries R_a, valence 5 R_b, 4 or less R_c, so the net can be built of rings of three
    sizes and springs of their six sums (1.0, 0.8, 0.7, 0.6, 0.5, 0.4 L).
    """
    if not ring_radii:
        return np.full(state.spring_count, float(ideal_length))
    valence = np.bincount(state.springs.ravel(), minlength=state.particle_count)
    radius = np.asarray(ring_radii)[np.clip(6 - valence, 0, len(ring_radii) - 1)] * ideal_length
    return radius[state.springs[:, 0]] + radius[state.springs[:, 1]]


def attach_free_particles_to_faces(constraints: CellConstraints, state: NetState) -> tuple[NetState, int]:
    """Free particles the cell clamp put on a face become particles of that face: (the state with
    them, how many).

    A free particle is clamped into the cell (constraints.py); once it reaches a mirror it stays
    on it, sliding, as a boundary particle.
    """
    free = np.flatnonzero(state.kind == FREE)
    distance = np.abs(state.positions[free] @ constraints.normals.T - constraints.offsets)
    touching = distance <= 1e-12 * constraints.size
    hit = touching.any(axis=1)
    if not hit.any():
        return state, 0
    idx, face = free[hit], np.argmax(touching[hit], axis=1)
    kind, constraint, on_faces = state.kind.copy(), state.constraint.copy(), state.on_faces.copy()
    kind[idx] = FACE
    constraint[idx] = face
    on_faces[idx] = np.left_shift(1, face.astype(np.int64))
    return replace(state, kind=kind, constraint=constraint, on_faces=on_faces), len(idx)


def grow_pass(cell: Cell, constraints: CellConstraints, state: NetState, ideal_length: float, ring_radii: tuple,
              split_threshold: float, collapse_threshold: float, held_segments: int,
              rng: np.random.Generator) -> tuple[NetState, int, int]:
    """Split long springs, collapse short ones, re-triangulate: (new state, insertions, removals).

    Insertions count the new particles and the free particles that reached a face.  The thresholds
    are fractions of each spring's own ideal length.

    The projected Delaunay runs on every pass, so the springs follow the particles as they move.
    """
    state, attached = attach_free_particles_to_faces(constraints, state)
    lengths = spring_lengths(state)
    long_ = np.flatnonzero(lengths > split_threshold * state.rest_lengths)
    short = np.flatnonzero(lengths < collapse_threshold * state.rest_lengths)

    remove = np.zeros(state.particle_count, bool)
    touched = np.zeros(state.particle_count, bool)
    for e in short[np.argsort(lengths[short])]:
        i, j = state.springs[e]
        if touched[i] or touched[j]:
            continue
        r = removable_end(state, int(i), int(j))
        if r >= 0:
            remove[r] = True
            touched[i] = touched[j] = True

    springs = state.springs[long_]
    kind, cid = split_constraints(state, springs, boundary_spring_mask(state)[long_], held_segments)
    mid = 0.5 * (state.positions[springs[:, 0]] + state.positions[springs[:, 1]])
    free = kind == FREE
    if free.any():
        offset = rng.normal(size=(int(free.sum()), 2)) * (SPLIT_JITTER * lengths[long_][free])[:, None]
        mid[free] += offset[:, :1] * cell.base_u + offset[:, 1:] * cell.base_v
    faces_new, segs_new = element_masks(cell, kind, cid, mid / constraints.size)
    kept = NetState(
        positions=np.concatenate([state.positions[~remove], mid]),
        velocities=np.concatenate([state.velocities[~remove], np.zeros_like(mid)]),
        kind=np.concatenate([state.kind[~remove], kind]),
        constraint=np.concatenate([state.constraint[~remove], cid]),
        on_faces=np.concatenate([state.on_faces[~remove], faces_new]),
        on_segments=np.concatenate([state.on_segments[~remove], segs_new]),
        triangles=np.empty((0, 3), np.int32),  # the Delaunay below joins the particles again
        springs=np.empty((0, 2), np.int32),
        rest_lengths=np.empty(0),
    )
    n_old = int((~remove).sum())  # the new particles (after them) go onto their constraints
    projected = constraints.project(kept, kept.positions)
    kept = replace(kept, positions=np.concatenate([kept.positions[:n_old], projected[n_old:]]))
    new_state = retriangulate(cell, kept, ideal_length, ring_radii, constraints.size)
    return new_state, len(long_) + attached, int(remove.sum())


@dataclass(frozen=True)
class ThesisRunState:
    settled: bool  # the last finished level ended by the settle rule, not the step cap

    def to_array(self) -> np.ndarray:
        return np.array([float(self.settled)])

    @classmethod
    def from_array(cls, values: np.ndarray) -> "ThesisRunState":
        return cls(settled=bool(values[0]) if len(values) else False)


class ThesisEngine:
    """The thesis's model (section 3.2): springs only, the feature line b-c not held."""

    run_state_type = ThesisRunState

    def __init__(self, sim):
        self.forces = forces_for(sim.settings)
        feature = sim.cell.feature_line
        all_segments = (1 << len(sim.cell.segment_names)) - 1
        self.held_segments = all_segments & ~(1 << feature) if feature >= 0 else all_segments
        self.settled = False  # the last finished level ended by the settle rule, not the step cap

    def seed_state(self, sim) -> NetState:
        state = seed_state(sim.cell, UNIT, hold_feature_line=False, rest_length=sim.levels[0])
        return replace(state, rest_lengths=spring_rest_lengths(state, sim.levels[0], sim.settings.ring_radii))

    def iterate(self, sim) -> tuple[NetState, Event]:
        """Move; every ``topology_every`` iterations of a level, the growth pass."""
        state = self.move(sim)
        level_iteration = sim.level_iteration + 1  # counting this one
        if level_iteration % sim.settings.topology_every and level_iteration < sim.settings.level_step_cap:
            return state, Event.ITERATED
        return self.topology_pass(sim, state, level_iteration)

    def move(self, sim) -> NetState:
        """Sum the forces, move, project the constraints (the solver step, without topology): the
        moved net (``sim.net`` is left as it is)."""
        state = sim.net
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # checked just below
            force = sum(f(state) for f in self.forces)
            moved = sim.unit_constraints.project(state, state.positions + force * sim.settings.dt)
        if not np.isfinite(moved).all():
            raise SolverDiverged(f"the solver diverged at iteration {sim.iteration}")
        return replace(state, positions=moved, velocities=moved - state.positions)

    def topology_pass(self, sim, state: NetState, level_iteration: int) -> tuple[NetState, Event]:
        """The growth pass; the level ends when it settled, or at the level's step cap."""
        s = sim.settings
        L = sim.level_length
        max_move = float(np.sqrt(np.einsum("ij,ij->i", state.velocities, state.velocities)).max())
        new, splits, collapses = grow_pass(
            sim.cell, sim.unit_constraints, state, L, s.ring_radii, s.split_threshold, s.collapse_threshold,
            self.held_segments, sim.rng)
        # with the same particles, the same springs mean the same triangulation
        same_net = splits == 0 and collapses == 0 and np.array_equal(state.springs, new.springs)
        settled = same_net and max_move <= s.settle_tolerance * L
        if settled or level_iteration >= s.level_step_cap:
            self.settled = bool(settled)
            return new, Event.LEVEL_ENDED
        return new, Event.CHECKED

    def run_state(self) -> ThesisRunState:
        return ThesisRunState(settled=self.settled)

    def restore(self, run_state: ThesisRunState) -> None:
        self.settled = run_state.settled

    def half_turn_unfold(self, net: NetState) -> None:
        return None  # the thesis's springs hold the whole patch

    def metrics(self, sim) -> dict:
        return {
            "converged": bool(sim.finished and self.settled),
            "convergence_criterion": "the thesis's settle rule on its springs (not on the area): a topology pass "
                                     "changes nothing and no particle moved more than settle_tolerance*L; "
                                     "else level_step_cap",
        }

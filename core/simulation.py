"""The growth as an object: built from settings, advanced by ``step(n)``, saved as plain arrays.

One iteration (thesis mode): every force is summed, each particle moves by ``dt`` times its force
(``v = F dt``, ``x <- x + v``: no mass or acceleration), then every constraint is projected
exactly.  Every ``topology_every`` iterations the growth pass splits and collapses springs and
re-triangulates.  A level ends when a pass changes nothing and no particle moved more than
``settle_tolerance * L`` in the last iteration, or after ``level_step_cap`` iterations; then the
ideal length drops to the next level's.
"""

from __future__ import annotations

import numpy as np

from .cells import load_cell
from .constraints import CellConstraints
from .forces import SpringForce
from .growth import grow_pass
from .metrics import patch_metrics, triangle_areas
from .settings import Settings
from .state import NetState, seed_state
from .topology import check_disk, spring_lengths

HISTORY_COLUMNS = ("iteration", "level", "ideal_length", "particles", "springs", "triangles",
                   "mean_length_deviation", "patch_area", "level_end")
LOG_EVERY = 100  # iterations between history rows inside a level

_STATE_ARRAYS = ("positions", "velocities", "kind", "constraint", "on_faces", "on_segments",
                 "triangles", "springs", "rest_lengths")


class SolverDiverged(RuntimeError):
    """The state became non-finite; the last good state is kept."""


class Simulation:
    def __init__(self, settings: Settings):
        self.settings = settings.validated()
        self.cell = load_cell(settings.cell)
        self.size = float(settings.size)
        self.constraints = CellConstraints(self.cell, self.size)
        self.lengths = np.array(settings.levels()) * self.size
        self.forces = [SpringForce(settings.stiffness, settings.k, settings.damping)]
        feature = self.cell.feature_line
        all_segments = (1 << len(self.cell.segment_names)) - 1
        # The thesis's model does not hold the feature line b-c.
        self.held_segments = all_segments & ~(1 << feature) if feature >= 0 else all_segments
        self.rng = np.random.default_rng(settings.seed)
        self.state = seed_state(self.cell, self.size, hold_feature_line=False, rest_length=self.lengths[0])
        check_disk(self.cell, self.state, self.size)
        self.iteration = 0
        self.level = 0
        self.level_iteration = 0
        self.finished = False
        self.history: list[tuple] = []
        self._log(level_end=False)

    # --- the run ---------------------------------------------------------------------------
    @property
    def ideal_length(self) -> float:
        return float(self.lengths[min(self.level, len(self.lengths) - 1)])

    def step(self, n: int = 1) -> int:
        """Run up to ``n`` iterations (fewer when the growth finishes); return how many ran."""
        done = 0
        while done < n and not self.finished:
            self._iterate()
            done += 1
        return done

    def run(self, progress=None) -> None:
        """Run until the schedule's last level has settled; ``progress(sim)`` after each level."""
        level = self.level
        while not self.finished:
            self._iterate()
            if progress and self.level != level:
                level = self.level
                progress(self)

    def _iterate(self) -> None:
        self._move()
        self.iteration += 1
        self.level_iteration += 1
        if self.level_iteration % self.settings.topology_every == 0:
            self._topology_pass()
        elif self.level_iteration % LOG_EVERY == 0:
            self._log(level_end=False)

    def _move(self) -> None:
        """Sum the forces, move, project the constraints (the solver step, without topology)."""
        state = self.state
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # checked just below
            force = sum(f(state) for f in self.forces)
            moved = self.constraints.project(state, state.positions + force * self.settings.dt)
        if not np.isfinite(moved).all():
            raise SolverDiverged(f"the solver diverged at iteration {self.iteration}; the last good state is kept")
        state.velocities = moved - state.positions
        state.positions = moved

    def _topology_pass(self) -> None:
        s = self.settings
        L = self.ideal_length
        max_move = float(np.sqrt(np.einsum("ij,ij->i", self.state.velocities, self.state.velocities)).max())
        springs_before = self.state.springs
        self.state, splits, collapses = grow_pass(
            self.cell, self.constraints, self.state, L, s.split_threshold, s.collapse_threshold,
            self.held_segments, self.rng)
        # with the same particles, the same springs mean the same triangulation
        same_net = splits == 0 and collapses == 0 and np.array_equal(springs_before, self.state.springs)
        settled = same_net and max_move <= s.settle_tolerance * L
        if settled or self.level_iteration >= s.level_step_cap:
            self._log(level_end=True)
            self.level += 1
            self.level_iteration = 0
            if self.level >= len(self.lengths):
                self.finished = True
            else:
                self.state.rest_lengths[:] = self.ideal_length
        elif self.level_iteration % LOG_EVERY == 0:
            self._log(level_end=False)

    def _log(self, level_end: bool) -> None:
        st = self.state
        dev = float(np.mean(np.abs(spring_lengths(st) - st.rest_lengths) / st.rest_lengths))
        self.history.append((self.iteration, self.level, self.ideal_length, st.particle_count, st.spring_count,
                             len(st.triangles), dev, float(triangle_areas(st.positions, st.triangles).sum()),
                             int(level_end)))

    # --- figures ---------------------------------------------------------------------------
    def metrics(self) -> dict:
        m = patch_metrics(self.cell, self.constraints, self.state, self.ideal_length)
        m.update(iterations=self.iteration, level=self.level, levels=len(self.lengths), finished=self.finished)
        return m

    def level_rows(self) -> list[dict]:
        """The history rows logged at the end of each level."""
        return [dict(zip(HISTORY_COLUMNS, row)) for row in self.history if row[-1]]

    # --- saving and resuming ---------------------------------------------------------------
    def snapshot(self) -> dict[str, np.ndarray]:
        """The whole run state as plain arrays (float64 positions), enough to resume bit-identically."""
        out = {name: getattr(self.state, name).copy() for name in _STATE_ARRAYS}
        out["counters"] = np.array([self.iteration, self.level, self.level_iteration, int(self.finished)], np.int64)
        out["rng_state"] = _rng_to_array(self.rng)
        out["history"] = np.array(self.history, np.float64).reshape(-1, len(HISTORY_COLUMNS))
        return out

    @classmethod
    def from_snapshot(cls, settings: Settings, arrays: dict[str, np.ndarray]) -> "Simulation":
        sim = cls(settings)
        sim.state = NetState(**{name: np.array(arrays[name]) for name in _STATE_ARRAYS})
        sim.iteration, sim.level, sim.level_iteration, finished = (int(v) for v in arrays["counters"])
        sim.finished = bool(finished)
        sim.rng = _rng_from_array(arrays["rng_state"])
        sim.history = [(int(r[0]), int(r[1]), float(r[2]), int(r[3]), int(r[4]), int(r[5]), float(r[6]),
                        float(r[7]), int(r[8])) for r in arrays["history"]]
        check_disk(sim.cell, sim.state, sim.size, chart=False)
        return sim


def _rng_to_array(rng: np.random.Generator) -> np.ndarray:
    st = rng.bit_generator.state
    words = []
    for big in (st["state"]["state"], st["state"]["inc"]):
        words += [big & 0xFFFFFFFFFFFFFFFF, big >> 64]
    return np.array(words + [st["has_uint32"], st["uinteger"]], np.uint64)


def _rng_from_array(words: np.ndarray) -> np.random.Generator:
    w = [int(v) for v in words]
    bit = np.random.PCG64()
    bit.state = {"bit_generator": "PCG64", "state": {"state": w[0] | (w[1] << 64), "inc": w[2] | (w[3] << 64)},
                 "has_uint32": w[4], "uinteger": w[5]}
    return np.random.Generator(bit)

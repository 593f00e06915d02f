"""The growth as an object: built from settings, advanced by ``step(n)``, saved as plain arrays.

The Simulation owns what every mode shares -- the cell, the state, the schedule of ideal lengths,
the counters, the random numbers and the history -- and delegates one iteration to its mode's
engine (engine.py says what an engine is).  Only the Simulation moves the counters, logs history
rows and goes to the next level.

The engine computes in units of a (the cell's edge): :attr:`Simulation.net` is the net of a cell of
edge 1 -- what engines read and return and what snapshots store -- so the same settings give the same
net, bit for bit, at any cell size.  :attr:`Simulation.state` is that net at the cell's size, for
everything outside the engine (meshes, files, figures, fabrication).
"""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields, replace

import numpy as np

from ..model.cells import FACE, FIXED, FREE, SEGMENT, load_cell
from ..model.constraints import CellConstraints
from ..model.deadline import Deadline
from ..model.disk import check_disk
from ..model.engine import UNIT, Engine, Event
from ..model.errors import CellError, LimitExceeded, SnapshotError, SolverDiverged, TopologyError
from ..model.mesh import edge_lengths, edges_of
from ..model.settings import BOUNDS, MAX_ITERATIONS, MAX_LEVELS, Settings
from ..model.state import LENGTH_ARRAYS, STATE_ARRAYS, NetState, element_masks
from .metrics import history_metrics, patch_metrics, shape_metrics

HISTORY_COLUMNS = ("iteration", "level", "ideal_length", "particles", "springs", "triangles",
                   "mean_length_deviation", "length_deviation_spread", "length_cv", "mean_length", "patch_area",
                   "area_error",
                   "thesis_radius_deviation", "level_end")
_INTEGER_COLUMNS = {"iteration", "level", "particles", "springs", "triangles", "level_end"}
HISTORY_LENGTHS = ("ideal_length", "mean_length")  # the columns at the cell's size; the others are counts
HISTORY_AREAS = ("patch_area",)  # or relative figures
LOG_EVERY = 100  # iterations between history rows inside a level


@dataclass(frozen=True)
class Counters:
    """Where a run is: stored in a snapshot as ``"counters"``, int64 in this order."""

    iteration: int  # iterations run in all
    level: int  # the level running (len(levels) once finished, and while polishing after it)
    level_iteration: int  # iterations the level has run
    finished: bool  # the growth has ended

    def to_array(self) -> np.ndarray:
        return np.array(astuple(self), np.int64)

    @classmethod
    def from_array(cls, values) -> "Counters":
        """The counters of a snapshot's ``"counters"``; ValueError unless it holds four integers, the
        last 0 or 1."""
        values = np.asarray(values)
        if values.shape != (len(COUNTER_FIELDS),) or values.dtype.kind not in "iu":
            raise ValueError(f"counters are not {len(COUNTER_FIELDS)} integers")
        iteration, level, level_iteration, finished = (int(v) for v in values)
        if finished not in (0, 1):
            raise ValueError("counters' finished flag is not 0 or 1")
        return cls(iteration, level, level_iteration, bool(finished))


COUNTER_FIELDS = tuple(f.name for f in fields(Counters))
MAX_PARTICLES = BOUNDS["max_particles"][1]  # the most particles any settings let a patch hold


def make_engine(sim: "Simulation") -> Engine:
    """The engine of the simulation's mode (the settings are validated: the mode is one of MODES)."""
    if sim.settings.mode == "thesis":
        from ..thesis.engine import ThesisEngine

        return ThesisEngine(sim)
    from ..soap.engine import SoapEngine

    return SoapEngine(sim)


class Simulation:
    def __init__(self, settings: Settings):
        self.settings = settings.validated()
        self.cell = load_cell(settings.cell)
        self.size = float(settings.size)
        self.unit_constraints = CellConstraints(self.cell, UNIT)  # the engines' cell
        self.constraints = CellConstraints(self.cell, self.size)  # the cell at its size, for ``state``
        self.levels = np.array(settings.levels(), np.float64)  # the ideal lengths in units of a
        self.lengths = self.levels * self.size
        self.rng = np.random.default_rng(settings.seed)
        self.engine = make_engine(self)
        self.net = self.engine.seed_state(self)
        # the chart (the thesis's projected triangulation) exists only for patches that are graphs
        try:
            check_disk(self.cell, self.net, UNIT, chart=settings.mode == "thesis")
        except TopologyError as exc:  # the seed is the cell's data
            raise CellError(f"cell {self.cell.name}: its seed is not a disk the cell can grow ({exc})") from None
        self.iteration = 0
        self.level = 0
        self.level_iteration = 0
        self.finished = False
        self.history: list[tuple] = []
        self.log(level_end=False)
        self._good = self.snapshot()  # the last state that passed the disk check (the seed is checked)

    # --- the net ---------------------------------------------------------------------------
    @property
    def net(self) -> NetState:
        """The net in units of a (positions, velocities and rest lengths over the cell's size)."""
        return self._net

    @net.setter
    def net(self, net: NetState) -> None:
        self._net = net
        self._state = None

    @property
    def state(self) -> NetState:
        """The net at the cell's size (made from :attr:`net` when asked; read it, never change it)."""
        if self._state is None:
            self._state = self._net.scaled(self.size)
        return self._state

    @property
    def counters(self) -> Counters:
        return Counters(self.iteration, self.level, self.level_iteration, self.finished)

    @counters.setter
    def counters(self, counters: Counters) -> None:
        self.iteration, self.level, self.level_iteration, self.finished = astuple(counters)

    @property
    def level_length(self) -> float:
        """The current ideal length in units of a."""
        return float(self.levels[min(self.level, len(self.levels) - 1)])

    @property
    def ideal_length(self) -> float:
        """The current ideal length at the cell's size."""
        return self.level_length * self.size

    # --- the run ---------------------------------------------------------------------------
    def step(self, n: int = 1) -> int:
        """Run up to ``n`` iterations (fewer when the growth finishes); return how many ran."""
        done = 0
        while done < n and not self.finished:
            self._iterate()
            done += 1
        return done

    def run(self, progress=None, time_limit: float | None = None, deadline: Deadline | None = None) -> None:
        """Run until the growth finishes; ``progress(sim)`` after each level.  With ``time_limit``
        (seconds from now) or a ``deadline`` (a command's, begun before), LimitExceeded once it has
        passed (checked at every iteration)."""
        deadline = deadline if deadline is not None else Deadline(time_limit)
        while not self.finished:
            if deadline.passed():
                raise LimitExceeded(f"the time limit of {deadline.seconds:g} s passed at iteration {self.iteration}; "
                                    f"kept the state reached")
            if self._iterate() is Event.LEVEL_ENDED and progress:
                progress(self)

    def polish(self, n: int) -> None:
        """``n`` more iterations on the final net after the growth finished (soap: Newton steps; its
        ``converged`` is re-checked before each, so it says whether the run's criterion still holds)."""
        for _ in range(n):
            self._iterate()

    def _iterate(self) -> Event:
        try:
            state, event = self.engine.iterate(self)
        except SolverDiverged as exc:  # back to the last state that passed the disk check
            self._restore(self._good)
            raise SolverDiverged(f"{exc}; kept the last state that passed the disk check (iteration "
                                 f"{self.iteration})") from None
        if state.particle_count > self.settings.max_particles:  # checked at every iteration
            raise LimitExceeded(f"the patch grew to {state.particle_count:,} particles at iteration {self.iteration}, "
                                f"more than max_particles {self.settings.max_particles:,}; kept the state before it")
        self.net = state
        self.iteration += 1
        self.level_iteration += 1
        if event is Event.LEVEL_ENDED and not self.finished:
            self.next_level()
        elif not self.finished and self.level_iteration % LOG_EVERY == 0:
            self.log(level_end=False)
        if event is not Event.ITERATED:
            self._good = self.snapshot()
        return event

    def next_level(self) -> None:
        """Log the level's end and move to the next ideal length (or finish after the last)."""
        self.log(level_end=True)
        self.level += 1
        self.level_iteration = 0
        if self.level >= len(self.lengths):
            self.finished = True
        else:  # every spring keeps its share of L (one length, or the ring sums of multiple lengths)
            ratio = self.levels[self.level] / self.levels[self.level - 1]
            self.net = replace(self.net, rest_lengths=self.net.rest_lengths * ratio)

    def log(self, level_end: bool) -> None:
        """Append a history row (HISTORY_COLUMNS) for the current state."""
        m = history_metrics(self.cell, self.constraints, self.state, self.ideal_length)
        m.update(iteration=self.iteration, level=self.level, level_end=int(level_end))
        self.history.append(tuple(_history_value(c, m[c]) for c in HISTORY_COLUMNS))

    # --- figures ---------------------------------------------------------------------------
    def metrics(self) -> dict:
        """Every figure of the current state (those a degenerate net has none of are NaN)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            m = patch_metrics(self.cell, self.constraints, self.state, self.ideal_length)
            m.update(shape_metrics(self.cell, self.constraints, self.state))  # both modes: their error is visible
        m.update(iterations=self.iteration, level=self.level, levels=len(self.lengths), finished=self.finished)
        m.update(self.engine.metrics(self))
        return m

    def last_row(self) -> dict:
        """The newest history row as a dict (HISTORY_COLUMNS)."""
        return dict(zip(HISTORY_COLUMNS, self.history[-1]))

    def level_rows(self) -> list[dict]:
        """The history rows logged at the end of each level."""
        return [dict(zip(HISTORY_COLUMNS, row)) for row in self.history if row[-1]]

    def state_from_net(self, positions: np.ndarray, kind: np.ndarray, constraint: np.ndarray,
                       triangles: np.ndarray) -> NetState:
        """A net in units of a (as :attr:`net`) from one edited outside the engine ((n, 3) positions at
        the cell's size, (n,) kinds and constraint ids, (t, 3) triangles): its constraints projected
        exactly, fixed particles' elements found where they are, springs at the current ideal length."""
        kind = np.array(kind, np.int8)  # copies: the state's arrays become read-only, not the caller's
        constraint = np.array(constraint, np.int32)
        positions = np.asarray(positions, np.float64) / self.size
        on_faces, on_segments = element_masks(self.cell, kind, constraint, positions)
        springs = edges_of(triangles) if len(triangles) else np.empty((0, 2), np.int32)
        edited = NetState(positions=positions, velocities=np.zeros_like(positions), kind=kind,
                          constraint=constraint, on_faces=on_faces, on_segments=on_segments,
                          triangles=np.array(triangles, np.int32), springs=springs,
                          rest_lengths=np.full(len(springs), self.level_length))
        projected = self.unit_constraints.project(edited, positions)
        on_faces, on_segments = element_masks(self.cell, kind, constraint, projected)
        return replace(edited, positions=projected, on_faces=on_faces, on_segments=on_segments)

    @classmethod
    def from_net(cls, settings: Settings, positions, kind, constraint, triangles) -> "Simulation":
        """A run going on from a net whose saved state is lost: its constraints re-projected
        (:meth:`state_from_net`), at the level whose ideal length its springs' spacing matches best."""
        from ..model.estimate import MEAN_EDGE

        sim = cls(settings)
        state = sim.state_from_net(positions, kind, constraint, triangles)
        if state.spring_count:
            spacing = float(edge_lengths(state.positions, state.springs).mean()) / MEAN_EDGE[settings.mode]
            sim.level = int(np.argmin(np.abs(np.log(sim.levels / spacing))))
        state = replace(state, rest_lengths=np.full(state.spring_count, sim.level_length))
        check_disk(sim.cell, state, UNIT, chart=False)
        sim.net = state
        return sim

    def with_settings(self, settings: Settings) -> "Simulation":
        """The same run state under changed settings of the same cell and mode: the level is kept (the
        last one when the new schedule is shorter; after a finished growth the first added level, so
        that a lower target refines the net grown so far) and the springs take its length.  A finished
        growth whose levels stay the same stays finished, as it is: it has no level left to run with
        whatever else changed.  Another cell size scales the net with it: the run state is in units of
        a, so it goes on bit for bit as it would have at the old size; the history's lengths and areas
        are scaled to the new size."""
        arrays = self.snapshot()
        if settings.size != self.size:
            arrays["history"] = _history_scaled(arrays["history"], settings.size / self.size)
        levels = len(settings.levels())
        counters = self.counters
        if counters.finished and settings.levels() == self.settings.levels():
            pass  # the same levels, all of them run: nothing to run with the rest of the change
        elif counters.level >= levels:  # a shorter schedule: its last level
            counters = replace(counters, level=levels - 1, finished=False)
        elif counters.finished:  # finished, and levels were added: they run next
            counters = replace(counters, level_iteration=0, finished=False)
        arrays["counters"] = counters.to_array()
        if not settings.ring_radii:  # before the snapshot is checked: it holds the new level's length
            level_length = settings.levels()[min(counters.level, levels - 1)]
            arrays["rest_lengths"] = np.full(len(arrays["springs"]), level_length)
        return Simulation.from_snapshot(settings, arrays)

    def half_turn_unfold(self):
        """The half-turn unfold that makes :attr:`net` from the engine's solved half
        (:meth:`Engine.half_turn_unfold <..model.engine.Engine.half_turn_unfold>`: which particles are
        images, the rotation and the shift in units of a), or None when the whole patch is solved."""
        return self.engine.half_turn_unfold(self.net)

    # --- saving and resuming ---------------------------------------------------------------
    def snapshot(self) -> dict[str, np.ndarray]:
        """The whole run state as plain arrays (float64 positions in units of a, as :attr:`net`), enough
        to resume bit-identically."""
        out = {name: getattr(self.net, name).copy() for name in STATE_ARRAYS}
        out["units_of_a"] = np.ones(1)
        out["counters"] = self.counters.to_array()
        out["rng_state"] = _rng_to_array(self.rng)
        out["engine"] = self.engine.run_state().to_array()
        out["history"] = np.array(self.history, np.float64).reshape(-1, len(HISTORY_COLUMNS))
        return out

    @classmethod
    def from_snapshot(cls, settings: Settings, arrays: dict[str, np.ndarray]) -> "Simulation":
        """The run of :meth:`snapshot`'s arrays; SnapshotError when they cannot be a state of the cell."""
        sim = cls(settings)
        check_snapshot(sim, arrays)
        sim._restore(arrays)
        check_disk(sim.cell, sim.net, UNIT, chart=False)
        sim._good = sim.snapshot()
        return sim

    def _restore(self, arrays: dict) -> None:
        net = {name: np.array(arrays[name]) for name in STATE_ARRAYS}
        if "units_of_a" not in arrays:  # saved before the engine computed in units of a: at the cell's size
            for name in LENGTH_ARRAYS:
                net[name] = net[name] / self.size
        self.net = NetState(**net)
        self.counters = Counters.from_array(arrays["counters"])
        self.rng = _rng_from_array(arrays["rng_state"])
        self.engine.restore(self.engine.run_state_type.from_array(np.asarray(arrays["engine"], np.float64)))
        self.history = [tuple(_history_value(c, v) for c, v in zip(HISTORY_COLUMNS, row)) for row in arrays["history"]]


SNAPSHOT_KEYS = STATE_ARRAYS + ("units_of_a", "counters", "rng_state", "engine", "history")
# The most rows a snapshot's history holds: a row per LOG_EVERY iterations and one per level end, for the
# longest schedule settings allow, HISTORY_RERUNS times over (a schedule changed while it runs runs
# levels again); a longer one is refused from its shape, before a row is read.
HISTORY_RERUNS = 4
MAX_HISTORY_ROWS = HISTORY_RERUNS * (MAX_ITERATIONS // LOG_EVERY + MAX_LEVELS + 1)
ENGINE_VALUES_BEYOND_PARTICLES = 2048  # the soap run state: its header and area window (<= 1001), then
# at most four values a particle


def check_snapshot_sizes(shapes: dict) -> None:
    """SnapshotError (one line) unless every array's shape (of ``shapes``: name -> tuple) is one a growth
    makes: its columns, and rows within what the settings' bounds let a growth hold (a disk's
    triangulation has at most 2n triangles and 3n springs for n particles).  From the shapes alone, so
    a stored state is checked before any of it is read."""
    n = shapes["positions"][0] if len(shapes.get("positions", ())) == 2 else 0
    if n > MAX_PARTICLES:
        raise SnapshotError(f"the saved state has {n:,} particles, more than any growth holds ({MAX_PARTICLES:,})")
    columns = {"positions": 3, "velocities": 3, "triangles": 3, "springs": 2, "history": len(HISTORY_COLUMNS)}
    rows = {"positions": n, "velocities": n, "kind": n, "constraint": n, "on_faces": n, "on_segments": n,
            "triangles": 2 * n, "springs": 3 * n, "rest_lengths": 3 * n, "units_of_a": 1,
            "counters": len(COUNTER_FIELDS), "rng_state": 6, "engine": 4 * n + ENGINE_VALUES_BEYOND_PARTICLES,
            "history": MAX_HISTORY_ROWS}
    for name, shape in shapes.items():
        if name not in rows:
            continue
        shape = tuple(shape)
        wanted = 2 if name in columns else 1
        if len(shape) != wanted or (name in columns and shape[1] != columns[name]):
            raise SnapshotError(f"the saved {name} has shape {shape}, not {wanted}-dimensional"
                                + (f" with {columns[name]} columns" if name in columns else ""))
        if shape[0] > rows[name]:
            holder = "any growth logs" if name == "history" else f"a state of {n:,} particles holds"
            raise SnapshotError(f"the saved {name} has {shape[0]:,} rows, more than {holder} ({rows[name]:,})")


def check_snapshot(sim: Simulation, arrays: dict) -> None:
    """SnapshotError (one line) unless ``arrays`` hold a state of ``sim``'s cell and schedule: every array
    there, of its shape and within its size (:func:`check_snapshot_sizes`, before anything is read),
    finite; kinds, constraint ids, triangle and spring indices in range; each particle's face and
    segment bits those of the cell's elements its constraint puts it on; the counters within the
    schedule and agreeing with the net (the springs' rest lengths are the level's ideal length when
    the settings have one length) and with the history."""
    missing = [k for k in SNAPSHOT_KEYS if k not in arrays and k != "units_of_a"]
    if missing:
        raise SnapshotError(f"the saved state lacks {', '.join(missing)}")
    a = {k: np.asarray(arrays[k]) for k in SNAPSHOT_KEYS if k in arrays}
    check_snapshot_sizes({k: v.shape for k, v in a.items()})
    n, e = len(a["positions"]), len(a["springs"])
    shapes = {"positions": (n, 3), "velocities": (n, 3), "kind": (n,), "constraint": (n,), "on_faces": (n,),
              "on_segments": (n,), "springs": (e, 2), "rest_lengths": (e,), "counters": (4,), "rng_state": (6,)}
    for key, shape in shapes.items():
        if a[key].shape != shape:
            raise SnapshotError(f"the saved {key} has shape {a[key].shape}, not {shape}")
    for key in ("positions", "velocities", "rest_lengths"):
        if not np.issubdtype(a[key].dtype, np.floating) or not np.isfinite(a[key]).all():
            raise SnapshotError(f"the saved {key} are not all finite numbers")
    for key in ("kind", "constraint", "on_faces", "on_segments", "triangles", "springs", "rng_state"):
        if a[key].dtype.kind not in "iu":
            raise SnapshotError(f"the saved {key} are not integers")
    # the engine's run state may hold an infinite "no move yet"; history rows NaN for figures a net has none of
    if not np.issubdtype(a["engine"].dtype, np.floating) or np.isnan(a["engine"]).any():
        raise SnapshotError("the saved engine state is not all numbers")
    try:
        sim.engine.run_state_type.from_array(a["engine"])
    except (IndexError, ValueError, OverflowError):
        raise SnapshotError("the saved engine state does not fit the engine of the mode") from None
    try:
        _rng_from_array(a["rng_state"])
    except (ValueError, TypeError, OverflowError):
        raise SnapshotError("the saved random state is not one of a PCG64 generator") from None
    _check_elements(sim.cell, a["kind"], a["constraint"], a["on_faces"], a["on_segments"])
    for key in ("triangles", "springs"):
        if a[key].size and (a[key].min() < 0 or a[key].max() >= n):
            raise SnapshotError(f"the saved {key} name particles that do not exist")
    if "units_of_a" in a and not (a["units_of_a"].shape == (1,) and a["units_of_a"][0] == 1):
        raise SnapshotError("the saved units_of_a is not [1]")
    try:
        c = Counters.from_array(a["counters"])
    except ValueError as exc:
        raise SnapshotError(f"the saved {exc}") from None
    levels = len(sim.lengths)
    if min(c.iteration, c.level, c.level_iteration) < 0 or c.level > levels or c.level_iteration > c.iteration \
            or c.finished != (c.level == levels):
        raise SnapshotError(f"the saved counters (iteration {c.iteration}, level {c.level}, its iteration "
                            f"{c.level_iteration}, finished {c.finished}) are not a point of the {levels}-level "
                            f"schedule")
    history = a["history"]
    if not 1 <= len(history) <= c.iteration + 1:  # a row at the start, then at most one an iteration
        raise SnapshotError(f"the saved history has {len(history):,} rows, not 1 to iterations + 1 "
                            f"({c.iteration + 1:,})")
    whole = [HISTORY_COLUMNS.index(name) for name in HISTORY_COLUMNS if name in _INTEGER_COLUMNS]
    if not np.isfinite(history[:, whole]).all():
        raise SnapshotError("the saved history's counts are not all numbers")
    if not sim.settings.ring_radii and e:  # one length: every spring's is the level's
        rest = a["rest_lengths"] / (1.0 if "units_of_a" in a else sim.size)
        level_length = float(sim.levels[min(c.level, levels - 1)])
        if np.abs(rest / level_length - 1.0).max() > 1e-9:
            raise SnapshotError(f"the saved springs' rest lengths are not the ideal length of the saved level "
                                f"{min(c.level + 1, levels)} of {levels} (L/a {level_length:g})")


def _check_elements(cell, kind, constraint, on_faces, on_segments) -> None:
    """SnapshotError unless kinds and constraint ids are the cell's and every particle's face and segment
    bits are those its constraint gives it (state.element_masks: a face particle its face, a segment
    particle its segment and the mirrors that contain it, a fixed one some mirrors and segments, a free
    one none)."""
    counts = {FACE: cell.face_count, SEGMENT: len(cell.segment_names)}
    if not np.isin(kind, (FREE, FIXED, FACE, SEGMENT)).all():
        raise SnapshotError("a saved particle has an unknown kind")
    for k, limit in counts.items():
        if ((constraint[kind == k] < 0) | (constraint[kind == k] >= limit)).any():
            raise SnapshotError(f"a saved particle's constraint id is out of range (the cell has {limit})")
    if (constraint[(kind == FREE) | (kind == FIXED)] != -1).any():
        raise SnapshotError("a saved free or fixed particle has a constraint id (they have -1)")
    faces, segments = on_faces.astype(np.int64), on_segments.astype(np.int64)
    all_segments = (1 << counts[SEGMENT]) - 1
    face, seg, fixed = kind == FACE, kind == SEGMENT, kind == FIXED
    wanted_faces = np.zeros(len(kind), np.int64)
    wanted_faces[face] = np.left_shift(1, constraint[face].astype(np.int64))
    wanted_faces[seg] = cell.segment_mirror_mask[constraint[seg]]
    wanted_segments = np.zeros(len(kind), np.int64)
    wanted_segments[seg] = np.left_shift(1, constraint[seg].astype(np.int64))
    wrong = ~fixed & ((faces != wanted_faces) | (segments != wanted_segments))
    wrong |= fixed & (((faces & ~cell.mirror_bits) != 0) | ((segments & ~all_segments) != 0))
    if wrong.any():
        i = int(np.argmax(wrong))
        raise SnapshotError(f"saved particle {i}'s face or segment bits ({int(faces[i]):#x}, {int(segments[i]):#x}) "
                            f"are not those of the cell's elements it lies on")


def _history_scaled(history: np.ndarray, ratio: float) -> np.ndarray:
    """History rows of a cell scaled by ``ratio``: lengths times it, areas times its square."""
    out = np.array(history, np.float64)
    for names, power in ((HISTORY_LENGTHS, 1), (HISTORY_AREAS, 2)):
        for name in names:
            out[:, HISTORY_COLUMNS.index(name)] *= ratio**power
    return out


def _history_value(column: str, value):
    if column in _INTEGER_COLUMNS:
        return int(value)
    return float("nan") if value is None else float(value)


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

"""From surface to parts: standard strut lengths on the surface, joint types, rings and a cut list.

- ``classes``: the coverage-optimal length classes (dynamic programming on the sorted lengths);
- ``standard_lengths``: the particles moved within the surface and their constraints until the struts
  take their class's length (sparse Levenberg-Marquardt, the half-turn kept exactly);
- ``struts``: the module's struts and joints as labelled copies of the patch's springs and particles;
- ``joints``: joint types up to rotation, mirror images apart;
- ``rings``: the thesis's rings (section 4.3) by module valence, their overlaps and interlocking;
- ``export``: module.obj, cutlist.csv, cutlist_summary.csv, joints.csv, cutlist.svg, rings.csv.

:func:`make_kit` runs it on a grown :class:`~tpms_grower.core.product.simulation.Simulation` and the
reference surface it is handed (the caller chooses it: core.product.reference).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ...model.deadline import UNLIMITED, Deadline
from ...model.errors import SettingsError
from ..metrics import MeshTopology, mesh_topology
from ...model.settings import MAX_FABRICATION_STARTS, MAX_STANDARD_LENGTHS as MAX_CLASSES
from ...soap.shape import ElementGeometry
from ..symmetry import SymmetryGroup, reflect, symmetry_group
from .joints import DEFAULT_JOINT_TOLERANCE_DEG, JOINT_TOLERANCES_DEG, joint_types, module_stars
from .standard_lengths import EDGE_WEIGHT, Rationalized, Reference, rationalize, solved_part
from .struts import ModuleStruts, module_struts

DEFAULT_TOLERANCE = 0.01
MAX_TOLERANCE = 0.5
MAX_SURFACE_TOLERANCE = 0.01  # times a


@dataclass(frozen=True)
class FabricationSettings:
    classes: int | None = 6  # K; None: the fewest that reach ``coverage``
    coverage: float | None = None  # the share of struts to put within the tolerance
    tolerance: float = DEFAULT_TOLERANCE  # relative to the class length
    surface_tolerance: float = 0.0  # times a: how far a particle may leave the grown surface
    joint_tolerance_deg: float = DEFAULT_JOINT_TOLERANCE_DEG
    starts: int = 1  # the fit's starts (Settings.fabrication_starts)

    def validated(self) -> "FabricationSettings":
        if self.classes is not None and self.coverage is not None:
            raise SettingsError("give either a number of standard lengths or a coverage, not both")
        if self.classes is None and self.coverage is None:
            raise SettingsError("give a number of standard lengths or a coverage")
        if self.classes is not None and not (isinstance(self.classes, (int, np.integer)) and
                                             1 <= self.classes <= MAX_CLASSES):
            raise SettingsError(f"the number of standard lengths must be a whole number from 1 to {MAX_CLASSES}, "
                                f"got {self.classes!r}")
        if self.coverage is not None and not 0 < self.coverage <= 1:
            raise SettingsError(f"the coverage must be a share in (0, 1], got {self.coverage!r}")
        if not 0 < self.tolerance <= MAX_TOLERANCE:
            raise SettingsError(f"the length tolerance must be in (0, {MAX_TOLERANCE:g}] (relative), got {self.tolerance!r}")
        if not 0 <= self.surface_tolerance <= MAX_SURFACE_TOLERANCE:
            raise SettingsError(f"the surface tolerance must be in [0, {MAX_SURFACE_TOLERANCE:g}] (times a), "
                                f"got {self.surface_tolerance!r}")
        if not (isinstance(self.starts, (int, np.integer)) and 1 <= self.starts <= MAX_FABRICATION_STARTS):
            raise SettingsError(f"the number of starts must be a whole number from 1 to {MAX_FABRICATION_STARTS}, "
                                f"got {self.starts!r}")
        if not 0 < self.joint_tolerance_deg <= 45:
            raise SettingsError(f"the joint angle tolerance must be in (0, 45] degrees, got {self.joint_tolerance_deg!r}")
        return self


@dataclass
class Kit:
    """The parts of a rationalized module."""
    cell: object
    size: float
    group: SymmetryGroup
    state: object  # the patch as rationalized (a NetState)
    grown: object  # the patch as grown
    rationalized: Rationalized
    struts: ModuleStruts  # of the rationalized module
    topology: MeshTopology
    stars: list
    joints: dict  # tolerance (deg) -> JointTypes
    joint_type: np.ndarray  # per module joint, its type at the default tolerance
    settings: FabricationSettings
    geometry: ElementGeometry
    unfold: object  # soap.HalfTurnUnfold of the grown state, or None
    reference: Reference
    searched: list = field(default_factory=list)  # (K, share within the tolerance) tried
    seconds: dict = field(default_factory=dict)

    def strut_lengths(self) -> np.ndarray:
        v, e = self.struts.mesh.vertices, self.struts.edges
        return np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)

    def figures(self) -> dict:
        r = self.rationalized
        w = r.weights
        special = r.special
        out = dict(r.figures)
        out.update(
            standard_lengths=[float(x) for x in r.classes.nominal],
            standard_lengths_over_a=[float(x / self.size) for x in r.classes.nominal],
            struts=int(len(self.struts.edges)),
            joints=int(len(self.struts.mesh.vertices)),
            special_struts=int(w[special].sum()),
            special_patch_springs=int(special.sum()),
            module_euler_characteristic=self.topology.euler_characteristic,
            module_boundary_loops=len(self.topology.boundary_loops),
            module_manifold=self.topology.manifold,
            joint_types={f"{t:g}": int((j.counts > 0).sum()) for t, j in self.joints.items()},
            joint_tolerance_deg=self.settings.joint_tolerance_deg,
            search=[{"classes": k, "share_within_tolerance": s} for k, s in self.searched],
            seconds=dict(self.seconds),
        )
        return out


def make_kit(sim, settings: FabricationSettings, reference: Reference, deadline: Deadline = UNLIMITED) -> Kit:
    """Rationalize the grown patch of ``sim`` and make its parts (the simulation is not changed),
    the particles held on the ``reference`` surface (core.product.reference.fine_reference);
    LimitExceeded when a phase would pass ``deadline``."""
    settings = settings.validated()
    deadline.phase("rationalizing the strut lengths")
    cell, size, state = sim.cell, sim.size, sim.state
    geometry = ElementGeometry(cell, sim.constraints)
    unfold = sim.half_turn_unfold()
    group = symmetry_group(cell)
    seconds = {}
    started = time.perf_counter()
    grown_module = reflect(cell, state, size)
    weights = module_struts(cell, state, grown_module).weights

    def attempt(k, edge_weight=EDGE_WEIGHT):
        return rationalize(geometry, state, weights, k, settings.tolerance, settings.surface_tolerance, unfold,
                           reference, starts=settings.starts, seed=sim.settings.seed, edge_weight=edge_weight,
                           deadline=deadline)

    searched = []
    if settings.classes is not None:
        result = attempt(settings.classes)
    else:
        result, searched = fewest_classes(lambda k: attempt(k, 0.0), settings.coverage)  # the +-T share alone
    seconds["rationalize"] = time.perf_counter() - started
    moved = state.copy()
    moved.positions = result.positions
    deadline.phase("making the module's struts")
    started = time.perf_counter()
    module = reflect(cell, moved, size)
    struts = module_struts(cell, moved, module)
    topology = mesh_topology(len(module.vertices), module.faces)
    seconds["module"] = time.perf_counter() - started
    deadline.phase("typing the joints")
    started = time.perf_counter()
    stars = module_stars(cell, moved.positions, moved.springs, moved.on_faces, moved.on_segments)
    owner = solved_part(moved, unfold, size).owner  # a half-turn image's star is its owner's, turned
    tolerances = sorted(set(JOINT_TOLERANCES_DEG) | {settings.joint_tolerance_deg})
    joints, joint_type = {}, None
    for t in tolerances:
        deadline.check("typing the joints")
        joints[t], per_joint = joint_types(stars, module.source, group.matrices, t, owner)
        if t == settings.joint_tolerance_deg:
            joint_type = per_joint
    seconds["joints"] = time.perf_counter() - started
    result.figures["constraint_residual_max_a"] = float(sim.constraints.residuals(moved).max() / size)
    if settings.classes is None:
        settings = replace(settings, classes=int(result.figures["classes"]))
    return Kit(cell, size, group, moved, state, result, struts, topology, stars, joints, joint_type, settings,
               geometry, unfold, reference, searched, seconds)


def fewest_classes(attempt, coverage: float):
    """The fewest K whose rationalization puts ``coverage`` of the struts within the tolerance
    (doubling, then bisecting; assumes more classes never cover less).  Returns (result, tried)."""
    tried, results = [], {}

    def run(k):
        results[k] = attempt(k)
        tried.append((k, results[k].figures["share_within_tolerance"]))
        return results[k].figures["share_within_tolerance"] >= coverage

    low, high = 0, 1
    while not run(high):
        low = high
        if high == MAX_CLASSES:
            raise SettingsError(f"even {MAX_CLASSES} standard lengths put only "
                                f"{100 * tried[-1][1]:.1f} % of the struts within the tolerance")
        high = min(2 * high, MAX_CLASSES)
    while high - low > 1:
        mid = (low + high) // 2
        if run(mid):
            high = mid
        else:
            low = mid
    return results[high], tried

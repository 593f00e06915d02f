"""``Object.tpms``: every setting of a surface, its display and its bake, as one PropertyGroup.

The solver settings mirror :class:`core.settings.Settings` field by field (same names, hard limits
from its BOUNDS); the translation to a ``Settings`` lives in ``operators/props_settings.py``.  Lengths of the schedule are
fractions of the cell size ``a`` (L/a); the cell size itself is a scene distance.
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from .core.model.cells import DEFAULT_CELL, available_cells, load_cell
from .core.model.errors import CellError
from .core.model.files import printable
from .core.model.settings import BOUNDS, DEFAULT_MODE


def _cell_items() -> list[tuple[str, str, str]]:
    """Every cell the engine has, from its data (core/model/cells/ and TPMS_DATA); a data folder's cell
    that cannot be loaded is left out of the menu, said in one line (once: at enabling)."""
    items = []
    for name in available_cells():
        try:
            cell = load_cell(name)
        except CellError as exc:
            print(f"TPMS: the cell {printable(name)} is left out: {exc}")
            continue
        title = printable(cell.title)
        items.append((name, title, f"{title}: grown in its kaleidoscopic cell, {cell.group_order} copies per module"))
    return items


CELL_ITEMS = _cell_items()
MODE_ITEMS = [
    ("SOAP", "Soap film", "Soap-film solver: the net relaxes towards a true minimal surface (area and spacing)"),
    ("THESIS", "Thesis", "The thesis's particle-spring model: springs only, one ideal length per level"),
]
DISPLAY_ITEMS = [
    ("PATCH", "Patch", "Show only the grown patch, the fundamental piece the solver works on"),
    ("MODULE", "Module", "Show the patch mapped by the cell's symmetry operations into the cube module"),
    ("LATTICE", "Lattice", "Show the module repeated as a lattice of X × Y × Z cells"),
]
LENGTHS_ITEMS = [
    ("SINGLE", "Single", "Every spring has the level's ideal length L"),
    ("MULTIPLE", "Multiple", "Rings of springs around a particle get their own lengths (fractions of L, thesis 4.3)"),
]
BAKE_ITEMS = [
    ("MODULE", "Module", "Bake the welded module (48 copies of the patch for P and D)"),
    ("LATTICE", "Lattice", "Bake the realized, welded lattice of X × Y × Z modules"),
]


def bounded(name: str) -> dict:
    """The hard limits of the property holding the Settings field ``name``: the core's BOUNDS, so that
    Blender neither clamps a value the core takes nor holds one it refuses."""
    low, high = BOUNDS[name]
    return {"min": low, "max": high}


def _editable(obj) -> bool:
    """Whether an update may change the surface: not for library data (its stack is the library's);
    the status line says why instead."""
    from .operators.surface import library_problem

    problem = library_problem(obj)
    if problem:
        obj.tpms.status = problem
    return not problem


def _stack_update(self, context):
    from .operators import stack

    obj = self.id_data
    if isinstance(obj, bpy.types.Object) and self.is_surface and _editable(obj):
        try:
            stack.update_stack(obj)
        except ReferenceError:
            pass


def _mode_update(self, context):
    from .operators.props_settings import mode_changed

    obj = self.id_data
    if isinstance(obj, bpy.types.Object) and (not self.is_surface or _editable(obj)):
        mode_changed(obj)


def _size_update(self, context):
    from .operators.cell_size import size_changed

    obj = self.id_data
    if isinstance(obj, bpy.types.Object) and self.is_surface and _editable(obj):
        size_changed(obj)


def _cell_update(self, context):
    from .operators.presets import cell_changed

    obj = self.id_data
    if isinstance(obj, bpy.types.Object) and self.is_surface and _editable(obj):
        cell_changed(obj)


class TPMS_ObjectSettings(bpy.types.PropertyGroup):
    is_surface: BoolProperty(
        name="TPMS Surface", default=False,
        description="Marks an object owned by TPMS Grower: its mesh is the solver's patch (no unit)")
    uid: StringProperty(
        name="Surface ID", default="",
        description="Identifies the surface's solver state across renames (internal, no unit)")

    # --- cell -------------------------------------------------------------------------------
    cell: EnumProperty(name="Cell", items=CELL_ITEMS, default=DEFAULT_CELL, update=_cell_update,
                       description="Which triply periodic minimal surface to grow (changing it resets the growth)")
    size: FloatProperty(
        name="Cell Size", default=2.0, **bounded("size"), soft_max=100.0, subtype='DISTANCE', unit='LENGTH',
        update=_size_update,
        description="Edge a of the cubic cell, in scene length units; changing it scales the growth (kept, "
                    "going on as it would have) and the wall thickness with it")
    description_size: FloatProperty(
        name="Description's Cell Size", default=0.0, min=0.0, options={'HIDDEN'},
        description="The cell size the description's lengths are for: its preset's (scene length units; 0: none)")
    mode: EnumProperty(name="Mode", items=MODE_ITEMS, default=DEFAULT_MODE.upper(), update=_mode_update,
                       description="Which model moves the particles; switching applies that mode's default "
                                   "preset for the cell, keeping the size, display and lattice (resets the growth)")

    # --- growth (ideal-length schedule) --------------------------------------------------------
    length_start: FloatProperty(
        name="Start Length", default=0.23, **bounded("length_start"), soft_min=0.002, precision=4,
        description="Ideal spring length L at the first level, as a fraction of the cell size a (L/a)")
    length_target: FloatProperty(
        name="Target Length", default=0.031, **bounded("length_target"), soft_min=0.002, precision=4,
        description="Ideal spring length L at the last level, as a fraction of the cell size a (L/a); "
                    "smaller means more particles")
    length_rate: FloatProperty(
        name="Rate", default=0.7, **bounded("length_rate"), soft_min=0.05, soft_max=0.95, precision=3,
        description="Each level's ideal length is the previous one times this factor (no unit, 0–1)")
    length_levels: StringProperty(
        name="Levels", default="",
        description="Explicit ideal lengths, comma-separated, largest first; empty: use start, target and rate (fractions L/a)")
    lengths: EnumProperty(name="Lengths", items=LENGTHS_ITEMS, default="SINGLE",
                          description="One ideal length for every spring, or ring lengths around each particle (choice)")
    ring_radii: StringProperty(
        name="Ring Radii", default="",
        description="With multiple lengths: ring radii as fractions of L, comma-separated, largest first (0–1)")

    # --- solver -------------------------------------------------------------------------------
    stiffness: FloatProperty(name="Stiffness", default=1.0, **bounded("stiffness"), soft_max=10.0,
                             description="Spring stiffness s: force per unit of length difference (1/time)")
    k: FloatProperty(name="k", default=10.0, **bounded("k"), soft_max=1000.0,
                     description="A stretched spring pulls k times harder than a compressed one pushes (ratio, no unit)")
    dt: FloatProperty(name="Time Step", default=0.02, **bounded("dt"), soft_max=1.0, precision=4,
                      description="Time step: a particle moves by this times its summed force per iteration (time)")
    damping: FloatProperty(name="Damping", default=0.0, **bounded("damping"),
                           description="Spring damper c: fraction of the relative velocity removed (0–1, no unit)")
    split_threshold: FloatProperty(
        name="Split", default=1.5, **bounded("split_threshold"), soft_max=4.0,
        description="A spring longer than this times L gets a new particle at its middle (multiple of L)")
    collapse_threshold: FloatProperty(
        name="Collapse", default=0.5, **bounded("collapse_threshold"),
        description="A spring shorter than this times L loses one of its particles (multiple of L)")
    topology_every: IntProperty(name="Topology Every", default=10, **bounded("topology_every"), soft_max=1000,
                                description="Iterations between growth (split, collapse, re-join) passes (iterations)")
    settle_tolerance: FloatProperty(
        name="Settle Tolerance", default=1e-4, **bounded("settle_tolerance"), precision=6,
        description="A level has settled when no particle moves more than this times L per iteration (multiple of L)")
    level_step_cap: IntProperty(name="Level Cap", default=3000, **bounded("level_step_cap"),
                                description="Iterations per level at most (iterations)")
    seed: IntProperty(name="Seed", default=0, **bounded("seed"),
                      description="Seed of the random numbers (jitter of new particles); same seed, same growth (no unit)")
    # soap mode (core/soap.py); the thesis mode ignores these
    newton_per_level: IntProperty(name="Newton per Level", default=1, **bounded("newton_per_level"),
                                  description="Soap: Newton iterations on the area at each level before the last "
                                              "(iterations)")
    refactor_every: IntProperty(name="Refactor Every", default=2, **bounded("refactor_every"),
                                description="Soap: Newton iterations per factorization of the area Hessian "
                                            "(iterations)")
    remesh_passes: IntProperty(name="Remesh Passes", default=1, **bounded("remesh_passes"),
                               description="Soap: remeshing passes at the start of each level (passes)")
    relax_iterations: IntProperty(name="Relax Iterations", default=8, **bounded("relax_iterations"),
                                  description="Soap: tangential spring relaxations in each remeshing pass "
                                              "(iterations)")
    final_relax_iterations: IntProperty(name="Final Relax", default=0, **bounded("final_relax_iterations"),
                                        description="Soap: extra relaxations before the last level's Newton "
                                                    "iterations (iterations)")
    area_window: IntProperty(name="Area Window", default=2, **bounded("area_window"),
                             description="Soap: converged when the relative area change stays at most 1e-10 over "
                                         "this many iterations (iterations)")
    exact_values: StringProperty(
        name="Exact Values", default="",
        description="The float64 values last applied from a preset (Blender keeps float properties in float32; "
                    "a property still equal to its float32 value keeps the exact number) (internal)")
    extra_settings: StringProperty(
        name="Extra Settings", default="",
        description="Further solver settings from a preset, as JSON (fields this panel does not show)")
    description: StringProperty(name="Description", default="",
                                description="What these settings are for (text, from the preset)")

    # --- live run -------------------------------------------------------------------------------
    substeps: IntProperty(name="Steps per Tick", default=50, min=1, max=100000,
                          description="Solver iterations per viewport update at most (iterations)")
    time_budget: FloatProperty(name="Time Budget", default=30.0, min=1.0, max=2000.0,
                               description="Solver time per viewport update at most, in milliseconds")
    tick_interval: FloatProperty(name="Tick Interval", default=0.04, min=0.0, max=2.0,
                                 description="Seconds between viewport updates while growing (seconds)")

    # --- reflect & lattice ----------------------------------------------------------------------
    display: EnumProperty(name="Display", items=DISPLAY_ITEMS, default="MODULE", update=_stack_update,
                          description="What the viewport and renders show; the viewport falls back to a smaller "
                                      "level when it would be too heavy, a render never does (choice)")
    lattice_x: IntProperty(name="X", default=2, min=1, max=10, update=_stack_update,
                           description="Modules along X in the lattice (cells)")
    lattice_y: IntProperty(name="Y", default=2, min=1, max=10, update=_stack_update,
                           description="Modules along Y in the lattice (cells)")
    lattice_z: IntProperty(name="Z", default=2, min=1, max=10, update=_stack_update,
                           description="Modules along Z in the lattice (cells)")
    weld: BoolProperty(name="Weld Seams", default=False, update=_stack_update,
                       description="Realize the copies and join them at the seam vertices the solver knows "
                                   "(slower; the live view already matches normals across seams)")
    use_solidify: BoolProperty(name="Thickness", default=False, update=_stack_update,
                               description="Show, render and bake the surface as a shell: two sheets offset by half "
                                           "the thickness to each side, closed by rims where the module or lattice "
                                           "ends (a bake is one closed solid, for printing)")
    thickness: FloatProperty(name="Thickness", default=0.02, min=0.0, soft_max=1.0, subtype='DISTANCE',
                             unit='LENGTH', update=_stack_update,
                             description="Wall thickness of the shell, in scene length units (a new surface's is "
                                         "1 % of its cell size; a new cell size scales it); the panel states "
                                         "the largest that cannot fold (from the patch's sharpest curvature)")
    display_effective: StringProperty(name="Shown", default="",
                                      description="The display level actually shown after the face-count fallback (read only, text)")

    # --- bake ---------------------------------------------------------------------------------
    bake_what: EnumProperty(name="Bake", items=BAKE_ITEMS, default="MODULE",
                            description="What Bake turns into a plain mesh object (choice)")
    bake_struts: BoolProperty(name="Struts", default=False,
                              description="Also bake the springs as a mesh of edges (struts), no faces")
    record_stages: BoolProperty(name="Record Stages", default=False,
                                description="While growing, keep a copy of the state in a hidden collection "
                                            "'<name> Stages': in soap mode at the end of every level, in thesis "
                                            "mode every N ticks (on/off)")
    record_every: IntProperty(name="Every", default=20, min=1, max=100000,
                              description="Thesis mode: ticks between recorded stages (ticks)")

    # --- status (written by the operators) -----------------------------------------------------
    # Fabrication (operators/fabricate.py): what tpms.rationalize uses when it is not told
    parts_lengths: IntProperty(name="Standard Lengths", default=6, min=1, max=64,
                               description="Standard strut lengths to rationalize to (a count, 1 to 64)")
    parts_coverage: FloatProperty(name="Coverage", default=0.0, min=0.0, max=1.0,
                                  description="When above 0: the fewest lengths that put this share of the struts "
                                              "within the tolerance (a share, 0 to 1; 0: off)")
    parts_tolerance: FloatProperty(name="Tolerance", default=0.01, min=1e-4, max=0.5, precision=4,
                                   description="A strut within this share of its class length is standard (relative)")
    parts_surface_tolerance: FloatProperty(name="Surface Tolerance", default=0.0, min=0.0, max=0.01, precision=6,
                                           description="How far a particle may leave the surface (a fraction of the size)")
    parts_starts: IntProperty(name="Starts", default=1, min=1, max=200,
                              description="Starts of the fit; more try random ones, worth it on coarse nets (a count)")
    parts_tube_radius: FloatProperty(name="Tube Radius", default=0.04, min=0.001, max=0.5,
                                     description="Baked strut tubes' radius (a fraction of the mean strut length)")
    parts_status: StringProperty(name="Parts", default="", description="What the last rationalization found (text)")
    status: StringProperty(name="Status", default="", description="What the last operation reported (text)")


classes = (TPMS_ObjectSettings,)

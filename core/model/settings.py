"""Settings of a growth, and presets: JSON files that name a cell and never define one."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from .cells import CELL_DIR, DEFAULT_CELL, cell_name, data_files, load_cell
from .errors import CellError, SettingsError
from .files import DataFileError, data_folders, printable, read_text, shadowed

PRESET_DIR = Path(__file__).resolve().parents[2] / "presets"
PRESET_SCHEMA_VERSION = 1
PRESET_SIZE_LIMIT = 1_000_000  # bytes
PRESET_DEPTH_LIMIT = 8  # nesting of lists and objects
MODES = ("thesis", "soap")
DEFAULT_MODE = "soap"  # the true minimal surface
DEFAULT_PRESET = "P"
QUALITIES = ("draft", "default", "fine")
MIN_LENGTH = 0.002  # L/a; about 15 000 particles in the thesis's P patch
MIN_LENGTH_BY_MODE = {"thesis": MIN_LENGTH, "soap": 0.00025}  # soap: about 1.3 million particles in the P patch
MAX_LENGTH = 0.5  # L/a; longer springs do not fit the cell (the thesis's solver diverges at 0.7)
MAX_LEVELS = 64
MAX_ITERATIONS = 1_000_000  # levels times level_step_cap: the most iterations a growth may run
MAX_DESCRIPTION = 2000  # characters
MAX_STANDARD_LENGTHS = 64
MAX_FABRICATION_STARTS = 200

# The settings by concern: every field of Settings but what the surface is (cell, mode, size,
# description) belongs to exactly one.  A setting means one thing in every mode that reads it.
CONCERNS = {
    "schedule": ("length_levels", "length_start", "length_target", "length_rate", "level_step_cap", "max_particles"),
    "spacing": ("split_threshold", "collapse_threshold"),  # both modes' rule for a spring's length
    "thesis_springs": ("stiffness", "k", "dt", "damping", "topology_every", "settle_tolerance", "ring_radii", "seed"),
    "remeshing": ("remesh_passes", "relax_iterations", "final_relax_iterations", "spacing_rounds",
                  "final_spacing_rounds", "spacing_band", "subdivided_levels", "curvature_grid_levels"),
    "sizing": ("sizing_exponent", "sizing_ratio", "sizing_gradation", "sizing_mirror"),
    "newton": ("newton_per_level", "refactor_every", "area_window", "saddle_levels"),
    "fabrication": ("standard_lengths", "fabrication_starts"),
}
# The solver settings each mode reads, besides the schedule (the others it ignores): the Solver panel
# shows a mode's own only.
MODE_FIELDS = {
    "thesis": CONCERNS["spacing"] + CONCERNS["thesis_springs"] + ("level_step_cap",),
    "soap": CONCERNS["spacing"] + ("level_step_cap",) + CONCERNS["newton"] + CONCERNS["remeshing"] + CONCERNS["sizing"],
}

# Every number a setting may take: (smallest, largest), both included; every value is also finite.
# The Blender properties take their hard limits from here, so no value is clamped without a word.
BOUNDS = {
    "size": (1e-6, 1e6),
    "length_start": (1e-6, 1.0),
    "length_target": (1e-6, 1.0),
    "length_rate": (1e-3, 0.999),
    "stiffness": (1e-9, 1e6),
    "k": (1e-9, 1e6),
    "dt": (1e-9, 10.0),
    "damping": (0.0, 0.999),
    "split_threshold": (1.01, 10.0),
    "collapse_threshold": (1e-3, 0.99),
    "topology_every": (1, 100_000),
    "settle_tolerance": (1e-12, 1.0),
    "level_step_cap": (1, 100_000),
    "seed": (0, 2**31 - 1),
    "newton_per_level": (1, 1000),
    "refactor_every": (1, 1000),
    "remesh_passes": (1, 10),
    "relax_iterations": (0, 10_000),
    "final_relax_iterations": (0, 100_000),
    "area_window": (1, 1000),
    "spacing_rounds": (0, 100),
    "final_spacing_rounds": (0, 100),
    "spacing_band": (1.01, 1.99),
    "max_particles": (1, 100_000_000),
    "saddle_levels": (0, 64),
    "subdivided_levels": (0, 64),
    "curvature_grid_levels": (0, 64),
    "sizing_exponent": (0.0, 2.0),
    "sizing_ratio": (1.0, 100.0),
    "sizing_gradation": (1.01, 4.0),
    "sizing_mirror": (0.1, 1.0),
    "standard_lengths": (0, MAX_STANDARD_LENGTHS),
    "fabrication_starts": (1, MAX_FABRICATION_STARTS),
}


@dataclass(frozen=True)
class Settings:
    cell: str = DEFAULT_CELL
    mode: str = DEFAULT_MODE
    size: float = 650.0  # cube edge a, scene units
    length_levels: tuple[float, ...] = ()  # ideal lengths L/a, level by level; empty: start/target/rate
    length_start: float = 0.23
    length_target: float = 0.031
    length_rate: float = 0.7  # L shrinks by this factor per level
    stiffness: float = 1.0  # s: force per unit of length difference
    k: float = 10.0  # stretched springs pull k times harder than compressed ones push
    dt: float = 0.02  # time step: a particle moves by dt times its summed force
    damping: float = 0.0  # spring damper c, in [0, 1)
    split_threshold: float = 1.5  # a spring longer than this times L gets a new particle (both modes;
    # the thesis's rule is 1.5, the soap presets' 4/3)
    collapse_threshold: float = 0.5  # a spring shorter than this times L loses a particle (both modes)
    topology_every: int = 10  # iterations between topology passes
    settle_tolerance: float = 1e-4  # a level has settled when no particle moves more than this times L
    level_step_cap: int = 3000  # iterations per level at most (the soap mode's: its remeshing steps and
    # Newton steps; the thesis's: its moves); a level that reaches it ends unconverged
    ring_radii: tuple[float, ...] = ()  # thesis 4.3: ring radii / L by valence class; empty: one length
    seed: int = 0
    # soap mode (core/soap/); the thesis mode ignores these
    newton_per_level: int = 1  # Newton iterations on each level before the last
    refactor_every: int = 2  # Newton iterations per factorization of the area Hessian
    remesh_passes: int = 1  # remeshing passes at the start of each level
    relax_iterations: int = 8  # tangential spring relaxations in each remeshing pass
    final_relax_iterations: int = 0  # extra relaxations before the last level's Newton iterations
    area_window: int = 2  # iterations over which the relative area change must be <= 1e-10
    spacing_rounds: int = 0  # rounds per remeshing pass before the last level that split/collapse the
    # edge-length outliers (the defects they make are inherited by every finer level)
    final_spacing_rounds: int = 0  # the same in the last level's remeshing pass
    spacing_band: float = 1.25  # ... longer than this times the mean edge, or shorter than 2 minus it
    max_particles: int = 1_000_000  # the patch may not grow larger (estimated before, checked every iteration)
    subdivided_levels: int = 0  # the last levels that refine by splitting every edge of the level before
    # once (midpoint subdivision: each halves L and keeps the triangles' shapes) instead of remeshing
    curvature_grid_levels: int = 0  # the last levels built as a square grid in the surface's curvature-line
    # coordinates (core/curvature_grid.py: the least area error per triangle; cells with curvature_grid data),
    # never the first (a grid is built from the level before): a shorter schedule has fewer
    saddle_levels: int = 0  # the last levels whose Newton steps take the Hessian as it is, the full (capped)
    # step (a saddle: the batwing); the others shift an indefinite Hessian and halve steps that raise the area
    # the remeshing's target length (core/sizing.py): L times a factor per particle, (curvature /
    # its mean) ** -sizing_exponent (0: uniform spacing, the even struts fabrication wants; 0.5: the least
    # area error per triangle), its largest over its smallest at most sizing_ratio, then times sizing_mirror on
    # the mirrors (below 1: a finer strip there, for the mirror angle), neighbours' within the factor
    # sizing_gradation
    sizing_exponent: float = 0.0
    sizing_ratio: float = 4.0
    sizing_gradation: float = 1.2
    sizing_mirror: float = 1.0
    # parts (core/product/fabrication): standard strut lengths to rationalize to after the growth (0: none)
    # and the fit's starts (more than one tries random ones: worth it on coarse nets)
    standard_lengths: int = 0
    fabrication_starts: int = 1
    description: str = ""

    def levels(self) -> tuple[float, ...]:
        """The ideal lengths L/a of the schedule, largest first, ending at the target."""
        if self.length_levels:
            return tuple(self.length_levels)
        out = [self.length_start]
        while out[-1] * self.length_rate > self.length_target * (1 + 1e-9):
            out.append(out[-1] * self.length_rate)
        if out[-1] > self.length_target:
            out.append(self.length_target)
        return tuple(out)

    def with_target(self, target: float) -> "Settings":
        """The same schedule, cut or extended to end at ``target`` (L/a); the soap mode's keeps halving."""
        if self.mode == "soap":
            # the soap growth halves L per level, so that each remeshing pass splits every edge once
            # (a level that splits only some edges leaves slivers): the whole schedule is rescaled
            # to halve down to the target from about the same first length
            first = self.levels()[0]
            k = max(0, round(math.log2(first / target)))
            if k and target * 2.0**k > MAX_LENGTH:  # rounded up past the longest spring the cell takes
                k -= 1
            return replace(self, length_levels=tuple(target * 2.0**i for i in range(k, -1, -1)))
        if self.length_levels:
            kept = tuple(l for l in self.length_levels if l > target * (1 + 1e-12))
            return replace(self, length_levels=kept + (target,))
        return replace(self, length_target=target)

    def level_count(self) -> int:
        """How many levels :meth:`levels` has, computed without building them."""
        if self.length_levels:
            return len(self.length_levels)
        if self.length_target >= self.length_start:
            return 1
        return 1 + math.ceil(math.log(self.length_target / self.length_start) / math.log(self.length_rate) - 1e-9)

    def validated(self) -> "Settings":
        """These settings, with the cell spelled as its data spells it, when every value is of its type
        and within BOUNDS, the schedule has at most MAX_LEVELS levels within the mode's lengths and the
        estimated patch stays within ``max_particles``; else SettingsError with one line saying which
        value and why."""
        check_cell_and_mode(self.cell, self.mode)
        for name, (low, high) in BOUNDS.items():
            _check_number(name, getattr(self, name), low, high, _FIELD_TYPES[name] == "int")
        for name in ("length_levels", "ring_radii"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or len(value) > MAX_LEVELS:
                raise SettingsError(f"{name} must be a list of at most {MAX_LEVELS} numbers")
            for v in value:
                _check_number(name, v, 0.0, 1.0, False, open_low=True)
        if any(b >= a for a, b in zip(self.length_levels, self.length_levels[1:])):
            raise SettingsError("length_levels must decrease")
        if not 0 < self.length_rate < 1:
            raise SettingsError(f"length_rate must be between 0 and 1, got {self.length_rate!r}")
        if self.length_target > self.length_start and not self.length_levels:
            raise SettingsError("length_target must not exceed length_start")
        if self.level_count() * self.level_step_cap > MAX_ITERATIONS:
            raise SettingsError(f"{self.level_count()} levels of at most level_step_cap {self.level_step_cap:,} "
                                f"iterations may run {self.level_count() * self.level_step_cap:,} iterations, more "
                                f"than {MAX_ITERATIONS:,}")
        if self.level_count() > MAX_LEVELS:
            raise SettingsError(f"the schedule has {self.level_count():,} levels, more than {MAX_LEVELS}: "
                                f"raise length_rate's distance from 1 or give length_levels")
        smallest = MIN_LENGTH_BY_MODE[self.mode]
        if min(self.levels()) < smallest:
            raise SettingsError(f"ideal length L/a = {min(self.levels()):g} is below the smallest supported {smallest:g}")
        if max(self.levels()) > MAX_LENGTH:
            raise SettingsError(f"ideal length L/a = {max(self.levels()):g} is larger than {MAX_LENGTH:g}: "
                                f"longer springs do not fit the cell")
        if self.mode == "soap" and self.subdivided_levels:
            levels = self.levels()
            if self.subdivided_levels >= len(levels):
                raise SettingsError(f"subdivided_levels {self.subdivided_levels} must be below the schedule's "
                                    f"{len(levels)} levels (the first grows from the seed)")
            for i in range(len(levels) - self.subdivided_levels, len(levels)):
                if abs(levels[i] / levels[i - 1] - 0.5) > 1e-9:
                    raise SettingsError(f"subdivided_levels {self.subdivided_levels}: a subdivided level halves L, "
                                        f"but level {i + 1} has L/a = {levels[i]:g} after {levels[i - 1]:g}")
        if self.mode == "soap" and self.curvature_grid_levels:
            if self.subdivided_levels:
                raise SettingsError("curvature_grid_levels and subdivided_levels exclude each other: a level is "
                                    "either a grid or a subdivision")
            try:
                grid = load_cell(self.cell).curvature_grid
            except CellError as exc:  # a malformed cell file: its own line
                raise SettingsError(str(exc)) from None
            if grid is None:
                raise SettingsError(f"cell {printable(self.cell)} has no curvature-line grid (no curvature_grid in "
                                    "its data): set curvature_grid_levels 0")
        # The thesis's collapse has no long-edge check (the soap remeshing refuses a collapse that would
        # make an edge longer than split_threshold * L), so there the halves of a split must stay.
        if self.mode == "thesis" and 2 * self.collapse_threshold >= self.split_threshold:
            raise SettingsError(
                f"collapse_threshold {self.collapse_threshold:g} must be below half the split_threshold "
                f"{self.split_threshold:g}, or the halves of a split spring would be collapsed again")
        if self.topology_every > self.level_step_cap:
            raise SettingsError(f"topology_every {self.topology_every} must not exceed level_step_cap "
                                f"{self.level_step_cap}: a level would end before its first topology pass")
        if any(b > a for a, b in zip(self.ring_radii, self.ring_radii[1:])):
            raise SettingsError("ring_radii must not increase (largest ring first)")
        if not isinstance(self.description, str) or len(self.description) > MAX_DESCRIPTION:
            raise SettingsError(f"description must be text of at most {MAX_DESCRIPTION} characters")
        from .estimate import patch_particles

        expected = patch_particles(self)
        if expected > self.max_particles:
            raise SettingsError(f"about {expected:,} particles estimated in the patch, more than max_particles "
                                f"{self.max_particles:,}: a longer target length, or raise max_particles")
        spelled = cell_name(self.cell)  # named in any case: the data's spelling from here on
        return self if self.cell == spelled else replace(self, cell=spelled)

    @property
    def remeshing(self) -> "Remeshing":
        """What the soap mode's remeshing reads."""
        return Remeshing(**{f.name: getattr(self, f.name) for f in fields(Remeshing)})

    def to_json_dict(self) -> dict:
        d = asdict(self)
        d["length_levels"] = list(self.length_levels)
        d["ring_radii"] = list(self.ring_radii)
        return d


@dataclass(frozen=True)
class Remeshing:
    """The settings the soap mode's remeshing takes (soap/remesh.py, soap/sizing.py): Settings' fields
    of the same names.  How many spacing rounds and relaxations a level gets, and whether it is
    subdivided or a grid, the engine decides from the level (soap/engine.py)."""
    split_threshold: float
    collapse_threshold: float
    remesh_passes: int
    relax_iterations: int
    spacing_band: float
    sizing_exponent: float
    sizing_ratio: float
    sizing_gradation: float
    sizing_mirror: float


_FIELD_TYPES = {f.name: f.type for f in fields(Settings)}


def _check_number(name: str, value, low, high, integer: bool, open_low: bool = False) -> None:
    """SettingsError unless ``value`` is an int (``integer``) or a finite number within [low, high]
    (``open_low``: (low, high])."""
    ok = not isinstance(value, bool) and isinstance(value, int if integer else (int, float))
    if ok and not integer:
        try:
            ok = math.isfinite(float(value))
        except OverflowError:  # an integer beyond any float
            ok = False
    if ok:
        ok = (low < value if open_low else low <= value) and value <= high
    if not ok:
        kind = "an integer" if integer else "a number"
        raise SettingsError(f"{name} must be {kind} in {'(' if open_low else '['}{low:g}, {high:g}], got "
                            f"{_shown(value)}")


def _shown(value) -> str:
    """A value for a message: at most 40 characters (a 5 000-digit integer is not repeated)."""
    try:
        text = repr(value)
    except ValueError:  # an integer with more digits than Python prints
        return f"an integer of over {sys.get_int_max_str_digits()} digits"
    return text if len(text) <= 40 else text[:37] + "..."


def settings_from_dict(data: dict, source: str) -> Settings:
    """Settings from a preset's JSON object; unknown keys and wrong types are errors."""
    if not isinstance(data, dict):
        raise SettingsError(f"preset {source}: not a JSON object")
    version = data.get("schema_version")
    if type(version) is not int or version != PRESET_SCHEMA_VERSION:  # not True, not 1.0
        raise SettingsError(f"preset {source}: schema_version must be {PRESET_SCHEMA_VERSION}")
    values = {}
    for key, value in data.items():
        if key in ("schema_version", "name", "expected_particles", "blender"):  # about the preset, or
            continue  # the Blender extension's display options (operators/presets.py reads them)
        if key not in _FIELD_TYPES:
            raise SettingsError(f"preset {source}: unknown key {key!r}")
        values[key] = _coerce(key, value, source)
    try:
        return Settings(**values).validated()
    except SettingsError as exc:
        raise SettingsError(f"preset {source}: {exc}") from None


def _coerce(key: str, value, source: str):
    kind = _FIELD_TYPES[key]
    bad = SettingsError(f"preset {source}: {key} has the wrong type ({type(value).__name__})")
    if kind == "str":
        if not isinstance(value, str):
            raise bad
        return value.lower() if key == "mode" else value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)
    try:
        if kind == "float" and number(value):
            return float(value)
        if kind != "float" and isinstance(value, list) and all(number(v) for v in value):
            return tuple(float(v) for v in value)
    except OverflowError:  # an integer beyond any float
        raise SettingsError(f"preset {source}: {key} is too large ({_shown(value)})") from None
    raise bad


def _not_json(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def check_cell_and_mode(cell: str, mode: str) -> None:
    """SettingsError unless ``cell`` names a cell (any case) and ``mode`` is one of MODES that the cell
    allows."""
    try:
        cell_name(cell)
        if mode not in MODES:
            raise SettingsError(f"unknown mode {mode!r}; available: {', '.join(MODES)}")
        message = mode_unavailable(cell, mode)  # the cell's data may rule a mode out (its reason, one line)
    except CellError as exc:  # no such cell, or its file cannot be read
        raise SettingsError(str(exc)) from None
    if message:
        raise SettingsError(message)


def preset_files() -> dict[str, Path]:
    """Name -> file of every preset: the shipped ones and those of the TPMS_DATA folders."""
    return data_files(PRESET_DIR, "presets")


def shadowed_data_files() -> list[str]:
    """One line for each cell or preset file of a TPMS_DATA folder that is left out: a shipped file (or
    an earlier data folder's) has its name, in some case."""
    lines = []
    for kind, builtin in (("cell", CELL_DIR), ("preset", PRESET_DIR)):
        for path, winner in shadowed(data_folders(builtin, f"{kind}s")):
            kept = f"the shipped {kind} {winner.stem}" if winner.parent == builtin else str(winner)
            lines.append(f"TPMS_DATA's {printable(str(path))} is ignored: {printable(kept)} has its name")
    return lines


def builtin_presets() -> list[str]:
    return sorted(preset_files())


def load_preset(name_or_path: str) -> tuple[str, Settings]:
    """A built-in preset by name (case-insensitive) or any preset file by path: (name, settings)."""
    path = Path(name_or_path)
    by_lower = {n.lower(): n for n in builtin_presets()}
    if name_or_path.lower() in by_lower:
        path = preset_files()[by_lower[name_or_path.lower()]]
    elif not path.suffix == ".json" or not path.exists():  # any other file is refused by read_preset_json
        shown = ", ".join(map(printable, builtin_presets()))
        raise SettingsError(f"unknown preset {name_or_path!r}; built-in: {shown}, or a path to a .json file")
    return path.stem, settings_from_dict(read_preset_json(path), printable(path.name))


def read_preset_json(path: Path):
    """The JSON of a preset file, at most PRESET_SIZE_LIMIT bytes and PRESET_DEPTH_LIMIT deep."""
    return parse_preset_text(read_preset_text(path), printable(path.name))


def read_preset_text(path: Path) -> str:
    """The text of a preset file: a regular file of at most PRESET_SIZE_LIMIT bytes; SettingsError otherwise."""
    try:
        return read_text(path, PRESET_SIZE_LIMIT, f"preset {printable(path.name)}")
    except DataFileError as exc:
        raise SettingsError(str(exc)) from None


def parse_preset_text(text: str, source: str):
    """JSON text of a preset, parsed within the size and depth limits; SettingsError otherwise."""
    if len(text) > PRESET_SIZE_LIMIT:
        raise SettingsError(f"preset {source}: more than {PRESET_SIZE_LIMIT:,} characters")
    depth = deepest = 0
    for ch in text:  # brackets inside strings count too: a bound, not a parse
        if ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    if deepest > PRESET_DEPTH_LIMIT:
        raise SettingsError(f"preset {source}: nested {deepest} deep, more than {PRESET_DEPTH_LIMIT}")
    try:
        return json.loads(text, parse_constant=_not_json)
    except ValueError as exc:  # JSONDecodeError, NaN, or an integer of more digits than Python converts
        raise SettingsError(f"preset {source}: cannot be read as JSON ({str(exc)[:120]})") from None


def mode_unavailable(cell: str, mode: str) -> str | None:
    """The one line saying why a cell cannot be grown in this mode (its cell data says so), or None."""
    reason = load_cell(cell).thesis_unavailable if mode == "thesis" else None
    name = printable(load_cell(cell).name)
    return f"the thesis mode is not available for cell {name}: {reason}" if reason else None


def preset_for(cell: str, mode: str, quality: str) -> str:
    """The built-in preset for a cell, mode and quality."""
    check_cell_and_mode(cell, mode)
    if quality not in QUALITIES:
        raise SettingsError(f"unknown quality {quality!r}; available: {', '.join(QUALITIES)}")
    # soap presets are named after the cell ("P", "P-fine"), the thesis's after cell and mode ("P-thesis")
    spelled = cell_name(cell)
    name = spelled + ("" if mode == "soap" else f"-{mode}") + ("" if quality == "default" else f"-{quality}")
    by_lower = {p.lower(): p for p in builtin_presets()}
    if name.lower() not in by_lower:
        raise SettingsError(f"no built-in preset for cell {printable(spelled)}, mode {mode}, quality {quality}")
    return by_lower[name.lower()]


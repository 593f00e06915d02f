"""Settings of a growth, and presets: JSON files that name a cell and never define one."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from .cells import cell_name, data_files
from .errors import CellError, SettingsError

PRESET_DIR = Path(__file__).resolve().parent.parent / "presets"
PRESET_SCHEMA_VERSION = 1
MODES = ("thesis", "soap")
DEFAULT_MODE = "soap"  # the true minimal surface
DEFAULT_PRESET = "P"
QUALITIES = ("draft", "default", "fine")
MIN_LENGTH = 0.002  # L/a; about 15 000 particles in the thesis's P patch
MIN_LENGTH_BY_MODE = {"thesis": MIN_LENGTH, "soap": 0.0008}  # soap: about 120 000 particles in the P patch


@dataclass(frozen=True)
class Settings:
    cell: str = "P"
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
    split_threshold: float = 1.5  # a spring longer than this times L gets a new particle
    collapse_threshold: float = 0.5  # a spring shorter than this times L loses a particle
    topology_every: int = 10  # iterations between topology passes
    settle_tolerance: float = 1e-4  # a level has settled when no particle moves more than this times L
    level_step_cap: int = 3000  # iterations per level at most
    ring_radii: tuple[float, ...] = ()  # thesis 4.3: ring radii / L by valence class; empty: one length
    seed: int = 0
    # soap mode (core/soap.py); the thesis mode ignores these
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
            return replace(self, length_levels=tuple(target * 2.0**i for i in range(k, -1, -1)))
        if self.length_levels:
            kept = tuple(l for l in self.length_levels if l > target * (1 + 1e-12))
            return replace(self, length_levels=kept + (target,))
        return replace(self, length_target=target)

    def validated(self) -> "Settings":
        check_cell_and_mode(self.cell, self.mode)
        positive = ["size", "length_start", "length_target", "stiffness", "k", "dt",
                    "split_threshold", "collapse_threshold", "settle_tolerance"]
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise SettingsError(f"{name} must be a positive finite number, got {value!r}")
        for value in self.length_levels:
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise SettingsError(f"length_levels must be positive finite numbers, got {value!r}")
        if any(b >= a for a, b in zip(self.length_levels, self.length_levels[1:])):
            raise SettingsError("length_levels must decrease")
        if not 0 < self.length_rate < 1:
            raise SettingsError(f"length_rate must be between 0 and 1, got {self.length_rate!r}")
        if self.length_target > self.length_start and not self.length_levels:
            raise SettingsError("length_target must not exceed length_start")
        smallest = MIN_LENGTH_BY_MODE[self.mode]
        if min(self.levels()) < smallest:
            raise SettingsError(f"ideal length L/a = {min(self.levels()):g} is below the smallest supported {smallest:g}")
        if max(self.levels()) > 1:
            raise SettingsError(f"ideal length L/a = {max(self.levels()):g} is larger than the cell")
        if not 0 <= self.damping < 1:
            raise SettingsError(f"damping must be in [0, 1), got {self.damping!r}")
        if self.collapse_threshold >= self.split_threshold:
            raise SettingsError(
                f"collapse_threshold {self.collapse_threshold:g} must be below split_threshold {self.split_threshold:g}")
        # The thesis's collapse has no long-edge check (the soap remeshing refuses a collapse that would
        # make an edge longer than split_threshold * L), so there the halves of a split must stay.
        if self.mode == "thesis" and 2 * self.collapse_threshold >= self.split_threshold:
            raise SettingsError(
                f"collapse_threshold {self.collapse_threshold:g} must be below half the split_threshold "
                f"{self.split_threshold:g}, or the halves of a split spring would be collapsed again")
        for name in ("topology_every", "level_step_cap", "newton_per_level", "refactor_every", "remesh_passes",
                     "area_window"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise SettingsError(f"{name} must be a positive integer, got {getattr(self, name)!r}")
        if not 1 < self.spacing_band < 2:
            raise SettingsError(f"spacing_band must be between 1 and 2, got {self.spacing_band!r}")
        for name in ("relax_iterations", "final_relax_iterations", "spacing_rounds", "final_spacing_rounds"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 0:
                raise SettingsError(f"{name} must be a non-negative integer, got {getattr(self, name)!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise SettingsError(f"seed must be a non-negative integer, got {self.seed!r}")
        for value in self.ring_radii:
            if not isinstance(value, (int, float)) or not math.isfinite(value) or not 0 < value <= 1:
                raise SettingsError(f"ring_radii must be fractions of L in (0, 1], got {value!r}")
        if any(b > a for a, b in zip(self.ring_radii, self.ring_radii[1:])):
            raise SettingsError("ring_radii must not increase (largest ring first)")
        return self

    def to_json_dict(self) -> dict:
        d = asdict(self)
        d["length_levels"] = list(self.length_levels)
        d["ring_radii"] = list(self.ring_radii)
        return d


_FIELD_TYPES = {f.name: f.type for f in fields(Settings)}


def settings_from_dict(data: dict, source: str) -> Settings:
    """Settings from a preset's JSON object; unknown keys and wrong types are errors."""
    if not isinstance(data, dict):
        raise SettingsError(f"preset {source}: not a JSON object")
    if data.get("schema_version") != PRESET_SCHEMA_VERSION:
        raise SettingsError(f"preset {source}: schema_version must be {PRESET_SCHEMA_VERSION}")
    values = {}
    for key, value in data.items():
        if key in ("schema_version", "name", "expected_particles"):  # about the preset, not settings
            continue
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
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        return float(value)
    if isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return tuple(float(v) for v in value)
    raise bad


def check_cell_and_mode(cell: str, mode: str) -> None:
    """SettingsError unless ``cell`` names a cell (any case) and ``mode`` is one of MODES."""
    try:
        cell_name(cell)
    except CellError as exc:
        raise SettingsError(str(exc)) from None
    if mode not in MODES:
        raise SettingsError(f"unknown mode {mode!r}; available: {', '.join(MODES)}")


def _preset_files() -> dict[str, Path]:
    return data_files(PRESET_DIR, "presets")


def builtin_presets() -> list[str]:
    return sorted(_preset_files())


def load_preset(name_or_path: str) -> tuple[str, Settings]:
    """A built-in preset by name (case-insensitive) or any preset file by path: (name, settings)."""
    path = Path(name_or_path)
    by_lower = {n.lower(): n for n in builtin_presets()}
    if name_or_path.lower() in by_lower:
        path = _preset_files()[by_lower[name_or_path.lower()]]
    elif not path.suffix == ".json" or not path.is_file():
        raise SettingsError(
            f"unknown preset {name_or_path!r}; built-in: {', '.join(builtin_presets())}, or a path to a .json file")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SettingsError(f"preset {path.name}: cannot be read as JSON ({exc})") from None
    return path.stem, settings_from_dict(data, path.name)


def preset_for(cell: str, mode: str, quality: str) -> str:
    """The built-in preset for a cell, mode and quality."""
    check_cell_and_mode(cell, mode)
    if quality not in QUALITIES:
        raise SettingsError(f"unknown quality {quality!r}; available: {', '.join(QUALITIES)}")
    # soap presets are named after the cell ("P", "P-fine"), the thesis's after cell and mode ("P-thesis")
    name = cell.upper() + ("" if mode == "soap" else f"-{mode}") + ("" if quality == "default" else f"-{quality}")
    if name.lower() not in {p.lower() for p in builtin_presets()}:
        raise SettingsError(f"no built-in preset for cell {cell}, mode {mode}, quality {quality}")
    return name


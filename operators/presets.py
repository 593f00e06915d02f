"""Presets as JSON data, never Python: the shipped ones in ``presets/`` and each TPMS_DATA folder's
``presets/`` (a data cell's), the user's own under ``bpy.utils.extension_path_user(<package>, path="presets")``.

A preset is the core's settings (``core.settings.settings_from_dict`` checks keys, types and bounds)
plus an optional ``"blender"`` object with the display: ``display``, ``lattice`` ([x, y, z]),
``weld``, ``substeps``, ``time_budget``.  On top of the core's checks, the extension refuses
ideal lengths below ``MIN_LENGTH`` (L/a, per mode) and more than ``MAX_LATTICE`` cells per axis; the patch's
particles are bounded by the core (``max_particles``: the solver's work is the patch, the lattice is
copies the viewport draws as instances).  A preset is validated as a whole (also against
the ranges of the Blender properties it sets) before anything changes, and applying it restores the
surface's properties when anything fails: a rejected preset changes nothing.

A cell chosen in the Cell menu applies that cell's default preset the same way (``cell_changed``), and a
preset made for another cell size than the surface keeps says so beside its description (``size_note``).

Names: surrounding white space is dropped; one case rule for save, apply and delete (a name matches
whatever its case); shipped names are reserved; saving over a preset of one's own needs Overwrite.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, StringProperty

from ..core.model.errors import GROWTH_ERRORS, SettingsError
from ..core.model.files import json_files, printable, shadowed, write_text
from ..core.model.settings import (DEFAULT_MODE, MIN_LENGTH_BY_MODE, PRESET_SCHEMA_VERSION, mode_unavailable,
                                   parse_preset_text, preset_files, read_preset_text, settings_from_dict)
from . import registry
from .compat import BLEND_RELATIVE_PATH
from .grow import stop_runs
from .props_settings import (apply_settings, applying, check_fits, default_settings, is_applying, keep_size, kept_size,
                             settings_from_props)
from .surface import active_surface, blend_path, figures, length_text, poll_growable, refresh

MIN_LENGTH = MIN_LENGTH_BY_MODE  # L/a per mode; the core's bounds (NEOVIUS-fine goes to 0.0014 in the soap mode)
MAX_LATTICE = 10  # cells per axis
BLENDER_KEYS = {"display": str, "lattice": list, "weld": bool, "substeps": int, "time_budget": (int, float)}
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.-]{0,62}$")


def _package() -> str:
    return __package__.rpartition(".")[0]


def _user_dir_path(create: bool) -> str:
    """Blender's path for the user's presets ("" when ``create`` fails: then a file is in its place)."""
    try:
        return bpy.utils.extension_path_user(_package(), path="presets", create=create)
    except (ValueError, RuntimeError):  # imported outside an extension repository (development)
        return bpy.utils.user_resource('CONFIG', path="tpms_grower_presets", create=create)


def user_dir(create: bool = True) -> Path:
    """The folder of the user's presets, made when ``create``; SettingsError (one line) when it cannot
    be a folder: a preset is saved there or nowhere."""
    path = Path(_user_dir_path(False))
    if create and (not _user_dir_path(True) or not path.is_dir()):
        why = "is a file, not a folder" if path.exists() else "cannot be made"
        raise SettingsError(f"the presets folder {printable(str(path))} {why}: nothing saved")
    return path


def builtin_paths() -> list[Path]:
    """The shipped presets and those of the TPMS_DATA folders (a data cell's presets)."""
    return sorted(preset_files().values(), key=lambda p: p.stem.lower())


def user_paths() -> list[Path]:
    """The user's presets: one file per name in any case, none that a shipped name (any case) hides."""
    folder = user_dir(create=False)
    shipped = {path.stem.lower() for path in builtin_paths()}
    mine = json_files([folder]) if folder.is_dir() else {}
    return sorted((path for name, path in mine.items() if name.lower() not in shipped), key=lambda p: p.stem.lower())


def hidden_user_presets() -> list[str]:
    """One line for each file in the user's presets folder that the preset menu leaves out (its name,
    in some case, is a shipped preset's or another file's of that folder)."""
    folder = user_dir(create=False)
    if not folder.is_dir():
        return []
    shipped = {path.stem.lower(): path for path in builtin_paths()}
    lines = [f"your preset {printable(str(path))} is not listed: {printable(winner.name)} has its name"
             for path, winner in shadowed([folder])]
    lines += [f"your preset {printable(str(path))} is not listed: the shipped preset "
              f"{printable(shipped[name.lower()].stem)} has its name"
              for name, path in json_files([folder]).items() if name.lower() in shipped]
    return lines


def parse_preset(text: str, source: str):
    """(settings, blender options) of a preset's text; raises SettingsError with a one-line message."""
    data = parse_preset_text(text, source)
    if not isinstance(data, dict):
        raise SettingsError(f"preset {source}: not a JSON object")
    data = dict(data)
    options = data.pop("blender", {})
    if not isinstance(options, dict):
        raise SettingsError(f"preset {source}: 'blender' must be an object")
    for key, value in options.items():
        if key not in BLENDER_KEYS:
            raise SettingsError(f"preset {source}: unknown key 'blender.{key}'")
        if isinstance(value, bool) and BLENDER_KEYS[key] is not bool or not isinstance(value, BLENDER_KEYS[key]):
            raise SettingsError(f"preset {source}: blender.{key} has the wrong type ({type(value).__name__})")
    if "display" in options and options["display"] not in ("PATCH", "MODULE", "LATTICE"):
        raise SettingsError(f"preset {source}: blender.display must be PATCH, MODULE or LATTICE")
    lattice = options.get("lattice", [1, 1, 1])
    if len(lattice) != 3 or not all(isinstance(v, int) and not isinstance(v, bool) for v in lattice):
        raise SettingsError(f"preset {source}: blender.lattice must be three whole numbers")
    if not all(1 <= v <= MAX_LATTICE for v in lattice):
        raise SettingsError(f"preset {source}: lattice {lattice} has more than {MAX_LATTICE} cells per axis "
                            "(or fewer than 1)")
    if not 1 <= options.get("substeps", 1) <= 100000 or not 1 <= options.get("time_budget", 1) <= 2000:
        raise SettingsError(f"preset {source}: substeps must be 1-100000 and time_budget 1-2000 ms")
    settings = settings_from_dict(data, source)
    check_fits(settings, source)
    smallest = min(settings.levels())
    if smallest < MIN_LENGTH[settings.mode]:
        raise SettingsError(f"preset {source}: ideal length L/a = {smallest:g} is below {MIN_LENGTH[settings.mode]:g} "
                            f"(the {settings.mode} mode's bound)")
    return settings, options  # the patch's particles are bounded by the core (max_particles)


def read_preset(path: Path):
    path = Path(path)
    return parse_preset(read_preset_text(path), printable(path.name))


def size_note(props) -> str:
    """What the description needs said when its preset was made for another cell size ("" when not)."""
    made_for = props.description_size
    if not props.description or not made_for or np.float32(made_for) == np.float32(props.size):
        return ""
    return f"The preset is for a = {made_for:g}; here a = {length_text(props.size)}, and its lengths scale with a."


def cell_changed(obj) -> None:
    """The user chose another cell (``Object.tpms.cell``'s update): its default preset for the mode (the
    default mode where the cell rules the mode out), keeping the cell size, the display and the lattice,
    and its seed at once -- what is shown is the new cell's surface and the description its preset's,
    never the old cell's net mapped by the new cell's symmetry."""
    props = obj.tpms
    if is_applying() or not props.is_surface:
        return
    ruled_out = mode_unavailable(props.cell, props.mode.lower())
    settings = default_settings(props.cell, DEFAULT_MODE if ruled_out else props.mode.lower())
    size = kept_size(props)
    with applying():
        apply_settings(props, settings)
        keep_size(props, size, settings)
    stop_runs(obj, f"the cell was changed to {props.cell}")
    sim = registry.reset_simulation(obj, settings_from_props(props))
    refresh(obj, sim)
    props.status = (f"cell {props.cell}: its default {props.mode.lower()} settings applied (cell size, display "
                    f"and lattice kept){f' ({ruled_out})' if ruled_out else ''}; {figures(sim)}")


def apply_preset(obj, path: Path) -> str:
    """Validate, then apply to the surface and reset it to the seed; nothing changes on an error."""
    settings, options = read_preset(path)
    props = obj.tpms
    before = {name: getattr(props, name) for name in props.bl_rna.properties.keys()
              if name != "rna_type" and not props.bl_rna.properties[name].is_readonly}
    with applying():
        try:
            _apply(obj, settings, options)
        except Exception:  # restore every property; the surface is untouched until the reset below
            for name, value in before.items():
                setattr(props, name, value)
            raise
    stop_runs(obj, "a preset was applied")
    sim = registry.reset_simulation(obj, settings_from_props(props))
    refresh(obj, sim)
    props.status = " ".join(filter(None, (f"preset {printable(Path(path).stem)} applied: "
                                         f"{settings.description or 'no description'}", size_note(props))))
    return props.status


def _apply(obj, settings, options: dict) -> None:
    props = obj.tpms
    size = kept_size(props)
    apply_settings(props, settings)
    keep_size(props, size, settings)  # the cell size is the scene's, not the preset's
    if "display" in options:
        props.display = options["display"]
    if "lattice" in options:
        props.lattice_x, props.lattice_y, props.lattice_z = options["lattice"]
    for key in ("weld", "substeps", "time_budget"):
        if key in options:
            setattr(props, key, options[key])
    settings_from_props(props)  # what was applied reads back as valid settings


def preset_dict(obj, name: str) -> dict:
    props = obj.tpms
    settings = settings_from_props(props)
    data = {"schema_version": PRESET_SCHEMA_VERSION, "name": name}
    data.update(settings.to_json_dict())
    data["blender"] = {"display": props.display, "lattice": [props.lattice_x, props.lattice_y, props.lattice_z],
                       "weld": bool(props.weld), "substeps": int(props.substeps),
                       "time_budget": float(props.time_budget)}
    return data


def find_preset(name: str, paths: list[Path] | None = None) -> Path | None:
    """The preset called ``name`` (any case, white space around it dropped); shipped ones first."""
    name = name.strip().lower()
    for path in (builtin_paths() + user_paths()) if paths is None else paths:
        if path.stem.lower() == name:
            return path
    return None


class TPMS_OT_preset_apply(bpy.types.Operator):
    """Apply a preset to the active surface (settings and display; the cell size stays) and reset it to the seed"""

    bl_idname = "tpms.preset_apply"
    bl_label = "Apply Preset"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Preset", description="Name of a shipped or saved preset")
    filepath: StringProperty(name="File", subtype='FILE_PATH', options=BLEND_RELATIVE_PATH,
                             description="A preset .json file (instead of a name; // is the .blend's folder)")

    @classmethod
    def poll(cls, context):
        obj = active_surface(context)
        return obj is not None and poll_growable(cls, obj)

    def execute(self, context):
        obj = active_surface(context)
        try:
            path = Path(blend_path(self.filepath)) if self.filepath else find_preset(self.name)
        except SettingsError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        if path is None:
            self.report({'ERROR'}, f"no preset called {self.name!r}")
            return {'CANCELLED'}
        try:
            message = apply_preset(obj, path)
        except GROWTH_ERRORS as exc:
            obj.tpms.status = str(exc)
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, message)
        return {'FINISHED'}


class TPMS_OT_preset_save(bpy.types.Operator):
    """Save the active surface's settings as a preset of your own (JSON, in the extension's user folder)"""

    bl_idname = "tpms.preset_save"
    bl_label = "Save Preset"

    name: StringProperty(name="Name", default="My preset",
                         description="Name of the preset: letters, digits, spaces, '-', '_' and '.'")
    overwrite: BoolProperty(name="Overwrite", default=False,
                            description="Replace a preset of your own of the same name (any case)")

    @classmethod
    def poll(cls, context):
        return active_surface(context) is not None

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        obj = active_surface(context)
        name = self.name.strip()
        if not NAME_PATTERN.fullmatch(name):
            self.report({'ERROR'}, f"preset name {self.name!r}: use letters, digits, spaces, '-', '_', '.'")
            return {'CANCELLED'}
        if find_preset(name, builtin_paths()) is not None:
            self.report({'ERROR'}, f"preset name {name!r} is a shipped preset's: choose another name")
            return {'CANCELLED'}
        existing = find_preset(name, user_paths())
        if existing is not None and not self.overwrite:
            self.report({'ERROR'}, f"a preset of yours is called {existing.stem!r}: tick Overwrite to replace it")
            return {'CANCELLED'}
        try:
            data = preset_dict(obj, name)
            parse_preset(json.dumps(data), name)  # never save what could not be loaded
            folder = user_dir()
        except GROWTH_ERRORS as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        path = folder / f"{name}.json"
        try:
            write_text(path, json.dumps(data, indent=2) + "\n")  # the old file stays whole until the new one is
            if existing is not None and existing.name != path.name and not existing.samefile(path):
                existing.unlink()  # the same name in another case: one file per name, once the new one is in
        except OSError as exc:
            self.report({'ERROR'}, f"cannot save preset {name} in {printable(str(folder))}: {exc.strerror or exc}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"saved preset {name} to {printable(str(path))}")
        return {'FINISHED'}


class TPMS_OT_preset_delete(bpy.types.Operator):
    """Delete one of your own presets (shipped presets cannot be deleted)"""

    bl_idname = "tpms.preset_delete"
    bl_label = "Delete Preset"

    name: StringProperty(name="Name", description="Name of a preset you saved")

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        path = find_preset(self.name, user_paths())
        if path is not None:
            try:
                path.unlink()
            except OSError as exc:
                self.report({'ERROR'}, f"cannot delete preset {printable(path.stem)}: {exc.strerror or exc}")
                return {'CANCELLED'}
            self.report({'INFO'}, f"deleted preset {printable(path.stem)}")
            return {'FINISHED'}
        self.report({'ERROR'}, f"no preset of yours called {self.name!r} (shipped presets cannot be deleted)")
        return {'CANCELLED'}


class TPMS_MT_presets(bpy.types.Menu):
    bl_idname = "TPMS_MT_presets"
    bl_label = "Presets"

    def draw(self, context):
        layout = self.layout
        for path in builtin_paths():
            layout.operator(TPMS_OT_preset_apply.bl_idname, text=printable(path.stem)).name = path.stem
        users = user_paths()
        if users:
            layout.separator()
            for path in users:
                row = layout.row(align=True)
                row.operator(TPMS_OT_preset_apply.bl_idname, text=printable(path.stem)).filepath = str(path)
                row.operator(TPMS_OT_preset_delete.bl_idname, text="", icon='X').name = path.stem
        layout.separator()
        layout.operator(TPMS_OT_preset_save.bl_idname, icon='ADD')


classes = (TPMS_OT_preset_apply, TPMS_OT_preset_save, TPMS_OT_preset_delete, TPMS_MT_presets)

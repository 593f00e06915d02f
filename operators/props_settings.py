"""An object's ``tpms`` properties <-> the engine's Settings.

Every Settings field with a same-named property is read from it; the fabrication fields from the
Fabrication panel's (``parts_lengths``, ``parts_starts``); the other fields without one come from
``extra_settings`` (JSON, written when a preset names them), else keep the engine's default.  Float
properties are float32 in Blender: the exact float64 value applied last is kept in
``exact_values`` and used while the property still shows it.
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from dataclasses import fields

import bpy
import numpy as np

from ..core.model.cells import cell_name
from ..core.model.errors import GROWTH_ERRORS, SettingsError
from ..core.model.settings import BOUNDS, Settings, check_cell_and_mode, load_preset, parse_preset_text, preset_for
from ..core.product.fabrication import FabricationSettings


def _floats(text: str, what: str) -> tuple[float, ...]:
    text = text.strip()
    if not text:
        return ()
    try:
        return tuple(float(v) for v in text.replace(";", ",").split(",") if v.strip())
    except ValueError:
        raise SettingsError(f"{what}: {text!r} is not a comma-separated list of numbers") from None


SPECIAL = {"cell", "mode", "size", "length_levels", "ring_radii", "description"}


def _plain_fields(props) -> list:
    """Settings fields that a same-named property of ``props`` holds directly (numbers)."""
    names = props.bl_rna.properties.keys()
    return [f for f in fields(Settings) if f.name not in SPECIAL and f.name in names]


def _exact(props) -> dict:
    """The exact values (a hidden property: JSON, setting name -> number); SettingsError (one line) when
    it is not that, bounded like a preset."""
    if not props.exact_values:
        return {}
    try:
        exact = parse_preset_text(props.exact_values, "text")
    except SettingsError as exc:
        raise SettingsError(f"the exact values (a hidden property) are not JSON ({str(exc)[:120]}); "
                            f"apply a preset to write them again") from None
    if not isinstance(exact, dict):
        raise SettingsError("the exact values (a hidden property) are not a JSON object; apply a preset to "
                            "write them again")
    return exact


def exact_float(props, name: str, exact: dict | None = None) -> float:
    """A float property as float64: the exact value applied last, while the property still shows it;
    else the bound of its setting that it shows (a float32 limit may lie a hair outside BOUNDS)."""
    value = getattr(props, name)
    known = (_exact(props) if exact is None else exact).get(name)
    if isinstance(known, float) and np.float32(known) == np.float32(value):
        return known
    for bound in BOUNDS.get(name, ()):
        if np.float32(bound) == np.float32(value):
            return float(bound)
    return float(value)


def typed(value: float) -> float:
    """A float property's value as the user typed it: the shortest decimal that float32 holds as this
    value (0.7, not 0.699999988079071), for the settings that are not the growth's and for messages."""
    return float(str(np.float32(value)))


def kept_size(props) -> float:
    """The cell size that stays when the settings are written anew: its exact value, or the one shown
    when the exact values are damaged (the writing replaces them)."""
    try:
        return exact_float(props, "size")
    except SettingsError:
        return float(props.size)


def remember_exact(props, values: dict) -> None:
    try:
        exact = _exact(props)
    except SettingsError:  # damaged: these values start it again
        exact = {}
    exact.update({k: float(v) for k, v in values.items()})
    props.exact_values = json.dumps(exact)


_applying = []  # non-empty while settings are written: the mode's update callback stands back


def is_applying() -> bool:
    """Whether the extension itself is writing settings now (an update callback then stands back)."""
    return bool(_applying)


@contextmanager
def applying():
    """Properties written by the extension itself (a preset, a new surface): no update reacts."""
    _applying.append(True)
    try:
        yield
    finally:
        _applying.pop()


def keep_size(props, size: float, settings: Settings) -> None:
    """After ``settings`` were written: the surface keeps its cell size ``size`` (the scene's); the
    preset's own is kept for its description, whose lengths are that a's."""
    props.size = size
    remember_exact(props, {"size": size})
    props.description_size = settings.size


def default_settings(cell: str, mode: str) -> Settings:
    """The cell's default built-in preset for the mode, or the engine's defaults."""
    try:
        return load_preset(preset_for(cell, mode, "default"))[1]
    except GROWTH_ERRORS:
        return Settings(cell=cell, mode=mode)


def mode_changed(obj) -> None:
    """The user switched the mode: that mode's default preset for the cell, keeping the cell size,
    the display and the lattice (``Object.tpms.mode``'s update)."""
    props = obj.tpms
    if _applying or not props.is_surface:
        return
    try:
        name, settings = load_preset(preset_for(props.cell, props.mode.lower(), "default"))
    except SettingsError as exc:
        props.status = f"mode {props.mode}: {exc}; the other settings are kept"
        return
    size = kept_size(props)
    with applying():
        apply_settings(props, settings)
        keep_size(props, size, settings)
    props.status = f"mode {props.mode}: preset {name} applied (cell size, display and lattice kept); press Grow"


def check_fits(settings: Settings, source: str) -> None:
    """SettingsError unless every value the settings give a property lies within that property's
    range (Blender would clamp it without a word); ``source`` names the preset in the message."""
    rna = type_properties()
    for f in fields(Settings):
        prop = rna.get(f.name)
        value = getattr(settings, f.name)
        if prop is None or prop.type not in ('INT', 'FLOAT') or isinstance(value, tuple):
            continue
        held = np.float32(value) if prop.type == 'FLOAT' else value  # what Blender stores (float32 limits too)
        if not prop.hard_min <= held <= prop.hard_max:
            raise SettingsError(f"preset {source}: {f.name} = {value!r} is outside the range Blender's "
                                f"property holds, [{prop.hard_min:g}, {prop.hard_max:g}]")


def type_properties() -> dict:
    """The RNA properties of ``Object.tpms`` by name."""
    group = bpy.types.Object.bl_rna.properties["tpms"].fixed_type
    return {p.identifier: p for p in group.properties}


def settings_from_props(props) -> Settings:
    """The core Settings of an object's ``tpms`` properties (validated)."""
    names = {f.name for f in fields(Settings)}
    values = {}
    if props.extra_settings.strip():
        try:  # bounded like a preset: Python 3.13's parser takes 5000 levels that 3.11's refuses
            extra = parse_preset_text(props.extra_settings, "text")
        except SettingsError as exc:
            raise SettingsError(f"extra settings are not JSON ({str(exc)[:120]})") from None
        if not isinstance(extra, dict):
            raise SettingsError("extra settings must be a JSON object of setting names and values")
        for key, value in extra.items():
            if key in names:
                values[key] = tuple(value) if isinstance(value, list) else value
    mode = props.mode.lower()
    check_cell_and_mode(props.cell, mode)
    exact = _exact(props)
    values.update(cell=props.cell, mode=mode, size=exact_float(props, "size", exact))
    for f in _plain_fields(props):
        values[f.name] = exact_float(props, f.name, exact) if f.type == "float" else int(getattr(props, f.name))
    values["length_levels"] = _floats(props.length_levels, "levels")
    values["ring_radii"] = _floats(props.ring_radii, "ring radii") if props.lengths == 'MULTIPLE' else ()
    if props.lengths == 'MULTIPLE' and not values["ring_radii"]:
        raise SettingsError("multiple lengths need ring radii (fractions of L, comma-separated)")
    values["description"] = props.description
    # the panel cannot hold standard_lengths 0 (the command line's growth makes no parts): that stays in
    # extra_settings, and while the growth's parts are made, their count is the panel's
    if values.get("standard_lengths"):
        values["standard_lengths"] = int(props.parts_lengths)
    values["fabrication_starts"] = int(props.parts_starts)
    try:
        return Settings(**{k: v for k, v in values.items() if k in names}).validated()
    except TypeError as exc:
        raise SettingsError(str(exc)) from None


def apply_settings(props, settings: Settings) -> None:
    """Write core Settings into an object's ``tpms`` properties (size kept as it is in the scene)."""
    with applying():
        _write_settings(props, settings)


def _write_settings(props, settings: Settings) -> None:
    props.cell = cell_name(settings.cell)
    props.mode = settings.mode.upper()
    plain = _plain_fields(props)
    for f in plain:
        setattr(props, f.name, getattr(settings, f.name))
    remember_exact(props, {f.name: getattr(settings, f.name) for f in plain if f.type == "float"})
    props.length_levels = ", ".join(repr(float(v)) for v in settings.length_levels)
    rings = settings.ring_radii
    props.lengths = 'MULTIPLE' if rings else 'SINGLE'
    props.ring_radii = ", ".join(repr(float(v)) for v in rings)
    props.description = settings.description
    _write_fabrication(props, settings)
    shown = SPECIAL | {f.name for f in plain} | {"fabrication_starts"}
    extra = {}
    for f in fields(Settings):
        if f.name not in shown:
            value = getattr(settings, f.name)
            extra[f.name] = list(value) if isinstance(value, tuple) else value
    props.extra_settings = json.dumps(extra) if extra else ""


def _write_fabrication(props, settings: Settings) -> None:
    """The Fabrication panel as the command line fits the settings' growth (``cli.resolve_fabrication``):
    their standard lengths (where they name none, the core's count) and starts, no coverage, the core's
    tolerances."""
    fit = FabricationSettings()
    props.parts_lengths = settings.standard_lengths or fit.classes
    props.parts_starts = settings.fabrication_starts
    props.parts_coverage = 0.0
    props.parts_tolerance = fit.tolerance
    props.parts_surface_tolerance = fit.surface_tolerance
    remember_exact(props, {"parts_tolerance": fit.tolerance, "parts_surface_tolerance": fit.surface_tolerance})

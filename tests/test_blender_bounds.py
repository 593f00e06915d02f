"""Blender's limits are the core's: every ``Object.tpms`` property holding a Settings field has the hard
min and max of that field's BOUNDS (as Blender's float32 holds them), its soft range lies within them,
and a preset may take a setting to either end of its bounds."""

from dataclasses import fields, replace

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import ext, extension  # noqa: F401
from tpms_grower.core.model.settings import BOUNDS, Settings

# The numeric properties that hold no Settings field, each with what bounds it instead.
NOT_SETTINGS = {
    # the live run in the viewport (operators/grow.py): how much solving per tick, never the result
    "substeps", "time_budget", "tick_interval",
    # the display and bake (operators/stack.py): the lattice of modules, the shell, recorded stages
    "lattice_x", "lattice_y", "lattice_z", "thickness", "record_every",
    # FabricationSettings (core/fabrication), bounded by its own validated() (operators/fabricate.py)
    "parts_lengths", "parts_coverage", "parts_tolerance", "parts_surface_tolerance", "parts_starts",
    "parts_tube_radius",
    # the preset's description (operators/presets.py): the cell size its lengths are for
    "description_size",
}


def numeric_properties() -> dict:
    group = bpy.types.Object.bl_rna.properties["tpms"].fixed_type
    return {p.identifier: p for p in group.properties if p.type in ('INT', 'FLOAT')}


@pytest.fixture(scope="module")
def mapped(extension):
    """The properties that hold a Settings field (the same name, props_settings' rule), by name."""
    numeric = numeric_properties()
    names = {f.name for f in fields(Settings)} & numeric.keys()
    obj = bpy.data.objects.new("bounds", None)
    try:  # props_settings reads these (size as the scene's cell size, the others as they are)
        assert names == {f.name for f in ext("operators.props_settings")._plain_fields(obj.tpms)} | {"size"}
    finally:
        bpy.data.objects.remove(obj)
    return {name: numeric[name] for name in sorted(names)}


def held(prop, value):
    """``value`` as the property holds it: an int, or a float32."""
    return int(value) if prop.type == 'INT' else float(np.float32(value))


def test_every_settings_property_has_its_bounds_as_hard_limits(mapped):
    assert len(mapped) == 20
    for name, prop in mapped.items():
        low, high = BOUNDS[name]
        assert (prop.hard_min, prop.hard_max) == (held(prop, low), held(prop, high)), name
        assert prop.hard_min <= prop.soft_min <= prop.soft_max <= prop.hard_max, name
        assert prop.hard_min <= prop.default <= prop.hard_max, name
    assert numeric_properties().keys() - mapped.keys() == NOT_SETTINGS


def test_a_setting_at_either_end_of_its_bounds_fits_its_property(mapped):
    check_fits = ext("operators.props_settings").check_fits
    for name, prop in mapped.items():
        for edge in BOUNDS[name]:
            check_fits(replace(Settings(), **{name: edge}), "edge")  # no SettingsError
        beyond = BOUNDS[name][1] * 2 + 1
        with pytest.raises(ext("core.model.errors").SettingsError, match=f"{name} = .* is outside the range"):
            check_fits(replace(Settings(), **{name: type(BOUNDS[name][1])(beyond)}), "beyond")


def test_a_float_property_at_its_hard_limit_reads_as_the_bound_the_core_takes(mapped):
    # Blender holds 1.01 as the float32 1.00999999: the Split slider at its minimum must still grow
    exact_float = ext("operators.props_settings").exact_float
    obj = bpy.data.objects.new("limits", None)
    try:
        for name, prop in mapped.items():
            if prop.type == 'FLOAT':
                for limit, bound in zip((prop.hard_min, prop.hard_max), BOUNDS[name]):
                    setattr(obj.tpms, name, limit)
                    assert exact_float(obj.tpms, name, {}) == bound, name
    finally:
        bpy.data.objects.remove(obj)

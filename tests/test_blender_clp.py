"""Schwarz CLP in Blender: the cell menu lists it, Grow grows its preset (the hexagon's corners fixed),
the stack shows the module's 4 copies and a lattice, welded, and the thesis mode grows it too."""

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import (add_surface, evaluated_faces, ext, extension, iterations_to_level, realized_faces,  # noqa: F401
                             scene)

STEPS = iterations_to_level("CLP", 4)  # L/a = 0.024: about 960 particles
HEXAGON = np.array([[0, 0, 0], [0, 0, 0.5], [0.5, 0, 0.5], [0.5, 0, 0], [0.5, 0.5, 0], [0, 0.5, 0]])


def test_the_cell_menu_lists_it(scene):
    cell_property = bpy.types.Object.bl_rna.properties["tpms"].fixed_type.properties["cell"]
    items = {item.identifier: item.name for item in cell_property.enum_items}
    assert items["CLP"] == "Schwarz CLP"


def test_grow_and_the_stack(scene):
    obj = add_surface(cell="CLP", mode="SOAP")
    assert bpy.ops.tpms.preset_apply(name="CLP") == {'FINISHED'}
    assert obj.tpms.cell == "CLP" and obj.tpms.mode == 'SOAP'
    assert bpy.ops.tpms.grow(steps=STEPS) == {'FINISHED'}
    sim = ext("operators.registry").cached(obj)
    a, T = obj.tpms.size, len(obj.data.polygons)
    assert sim.cell.name == "CLP" and T == len(sim.state.triangles) and len(obj.data.vertices) > 800
    np.testing.assert_array_equal(sim.state.positions[:6], HEXAGON * a)
    assert sim.constraints.residuals(sim.state).max() <= 1e-12 * a
    obj.tpms.display = 'MODULE'
    assert evaluated_faces(obj) == 4 * T
    obj.tpms.lattice_x, obj.tpms.lattice_y, obj.tpms.lattice_z = 2, 1, 2
    obj.tpms.display = 'LATTICE'
    assert evaluated_faces(obj) == 4 * T * 4
    obj.tpms.weld = True
    reflect = ext("core.product.symmetry").reflect
    assert realized_faces(obj) == (4 * T * 4, len(reflect(sim.cell, sim.state, a, (2, 1, 2)).vertices))
    obj.tpms.display = 'MODULE'
    assert realized_faces(obj) == (4 * T, len(reflect(sim.cell, sim.state, a).vertices))


def test_the_thesis_mode_grows_it(scene):
    obj = add_surface(cell="CLP", mode="THESIS")
    assert ext("core.model.settings").mode_unavailable("CLP", "thesis") is None
    assert bpy.ops.tpms.preset_apply(name="CLP-thesis") == {'FINISHED'}
    assert bpy.ops.tpms.grow(steps=300) == {'FINISHED'}
    sim = ext("operators.registry").cached(obj)
    assert sim.settings.mode == "thesis" and len(obj.data.vertices) > 20
    np.testing.assert_array_equal(sim.state.positions[:6], HEXAGON * obj.tpms.size)

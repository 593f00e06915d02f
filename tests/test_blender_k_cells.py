"""Neovius C(P), the batwing, I-WP and F-RD in Blender: the cell menu, the soap growth, its stack (the
group's copies, lattice multiples, welded), bake, save/reopen bit-identical, and the thesis mode
refused with its reason."""

import re

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import (add_surface, evaluated_faces, ext, extension, iterations_to_level, realized_faces,  # noqa: F401
                             scene)

CELLS = ["NEOVIUS", "BATWING", "IWP", "FRD"]
STEPS = {cell: iterations_to_level(cell, 5) for cell in CELLS}  # a few hundred particles
TITLES = {"NEOVIUS": "Neovius C(P)", "BATWING": "Schoen's batwing", "IWP": "Schoen's I-WP", "FRD": "Schoen's F-RD"}


def grown(cell, steps=None):
    obj = add_surface(cell=cell, mode="SOAP")
    bpy.ops.tpms.preset_apply(name=cell)
    assert obj.tpms.cell == cell and obj.tpms.mode == 'SOAP'
    assert bpy.ops.tpms.grow(steps=steps or STEPS[cell]) == {'FINISHED'}
    return obj


def test_the_cell_menu_lists_each_cell_by_its_title(scene):
    obj = add_surface(cell="P", mode="SOAP")
    items = {item.identifier: item.name for item in obj.tpms.bl_rna.properties["cell"].enum_items}
    assert {cell: items.get(cell) for cell in CELLS} == TITLES


@pytest.mark.parametrize("cell", CELLS)
def test_grows_and_its_stack_has_exact_face_counts(scene, cell):
    obj = grown(cell)
    registry = ext("operators.registry")
    sim = registry.cached(obj)
    a, T, copies = obj.tpms.size, len(obj.data.polygons), sim.cell.group_order
    assert sim.cell.name == cell and T == len(sim.state.triangles) and len(obj.data.vertices) >= 100
    assert sim.constraints.residuals(sim.state).max() <= 1e-12 * a
    obj.tpms.display = 'PATCH'
    assert evaluated_faces(obj) == T
    obj.tpms.display = 'MODULE'
    assert evaluated_faces(obj) == copies * T
    obj.tpms.lattice_x, obj.tpms.lattice_y, obj.tpms.lattice_z = 2, 1, 3
    obj.tpms.display = 'LATTICE'
    assert evaluated_faces(obj) == copies * T * 6
    obj.tpms.weld = True
    st = sim.state
    reflect = ext("core.product.symmetry").reflect
    lattice = reflect(sim.cell, st, a, (2, 1, 3))
    assert realized_faces(obj) == (copies * T * 6, len(lattice.vertices))
    obj.tpms.display = 'MODULE'
    module = reflect(sim.cell, st, a)
    assert realized_faces(obj) == (copies * T, len(module.vertices))  # every seam closed, nothing else merged


@pytest.mark.parametrize("cell", CELLS)
def test_bake(scene, cell):
    obj = grown(cell)
    T, copies = len(obj.data.polygons), ext("operators.registry").cached(obj).cell.group_order
    obj.tpms.bake_what = 'LATTICE'
    obj.tpms.lattice_x, obj.tpms.lattice_y, obj.tpms.lattice_z = 1, 2, 2
    before = set(bpy.data.objects)
    assert bpy.ops.tpms.bake() == {'FINISHED'}
    (lattice,) = set(bpy.data.objects) - before
    assert len(lattice.modifiers) == 0 and len(lattice.data.polygons) == copies * T * 4
    assert all(p.use_smooth for p in lattice.data.polygons)


@pytest.mark.parametrize("cell", CELLS)
def test_save_mid_growth_reopen_and_grow_on_is_bit_identical(scene, tmp_path, cell):
    first, then = STEPS[cell] - 3, 3
    grown(cell, first)
    path = str(tmp_path / "neo.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects[f"TPMS {cell}"]
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.tpms.grow(steps=then) == {'FINISHED'}
    resumed = ext("operators.registry").cached(obj)
    bpy.ops.wm.read_homefile(use_empty=True)
    straight = ext("core.product.simulation").Simulation(resumed.settings)
    straight.step(first + then)
    assert resumed.iteration == straight.iteration == first + then
    other = resumed.snapshot()
    for name, arr in straight.snapshot().items():  # bytes: the history holds NaN (these cells have no neck figure)
        assert arr.dtype == other[name].dtype and arr.shape == other[name].shape, name
        assert arr.tobytes() == other[name].tobytes(), name


@pytest.mark.parametrize("cell", CELLS)
def test_thesis_mode_is_refused_with_its_reason(scene, cell):
    with pytest.raises(RuntimeError, match=f"thesis mode is not available for cell {cell}"):
        bpy.ops.tpms.add_surface(cell=cell, mode="THESIS")
    obj = grown(cell, 1)
    obj.tpms.mode = 'THESIS'
    assert ext("core.model.settings").mode_unavailable(obj.tpms.cell, "thesis").startswith("the thesis mode")
    reason = ext("core.model.cells").load_cell(cell).thesis_unavailable
    with pytest.raises(RuntimeError, match=re.escape(reason[:40])):
        bpy.ops.tpms.grow(steps=1)

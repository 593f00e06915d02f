"""The designer's material on a surface (mesh data or object slot) is what every display shows and
renders -- patch, module, lattice, welded or not, thick or not, in the viewport and in the render
depsgraph -- and what Bake and Convert carry to the objects they make, and what the presentation
render uses unless its side colours are asked for."""

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import add_surface, ext, extension, scene  # noqa: F401
from test_blender_render import background_mask, frame, load_png, render

RED = (0.9, 0.02, 0.02, 1.0)
DISPLAYS = [("PATCH", False, False), ("PATCH", False, True),
            ("MODULE", False, False), ("MODULE", True, False), ("MODULE", False, True), ("MODULE", True, True),
            ("LATTICE", False, False), ("LATTICE", True, False), ("LATTICE", False, True), ("LATTICE", True, True)]


def grown(**props):
    obj = add_surface(cell="P", mode="SOAP")
    for key, value in props.items():
        setattr(obj.tpms, key, value)
    assert bpy.ops.tpms.grow(steps=200) == {'FINISHED'}
    return obj


def red(name="red"):
    """Red in Workbench (its viewport colour) and in Cycles (its surface shader)."""
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = RED
    mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = RED
    return mat


def show(obj, display, weld, thick):
    obj.tpms.display, obj.tpms.weld, obj.tpms.use_solidify = display, weld, thick
    obj.tpms.thickness = 0.02 * obj.tpms.size
    obj.tpms.lattice_x = 2


def face_materials(ob, mesh) -> dict:
    """{material name (None: no material): faces} of one evaluated mesh, as Blender looks them up."""
    index = np.zeros(len(mesh.polygons), np.int32)
    if len(index) and "material_index" in mesh.attributes:
        mesh.attributes["material_index"].data.foreach_get("value", index)
    tally = {}
    for i, n in zip(*np.unique(index, return_counts=True)):
        mat = ob.material_slots[i].material if i < len(ob.material_slots) else None
        tally[mat.name if mat else None] = tally.get(mat.name if mat else None, 0) + int(n)
    return tally


def viewport_materials(obj) -> dict:
    """Faces per material of everything the viewport draws for the surface (its mesh and its instances;
    an instance's object is read while the iteration is on it)."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    tallies = [face_materials(ev, ev.data)]
    tallies += [face_materials(inst.object, inst.object.data) for inst in dg.object_instances
                if inst.is_instance and inst.parent is not None and inst.parent.original == obj]
    total = {}
    for tally in tallies:
        for name, n in tally.items():
            total[name] = total.get(name, 0) + n
    return {name: n for name, n in total.items() if n}


class _Materials(bpy.types.RenderEngine):
    """Reads the faces per material of the surface's mesh from the render depsgraph; renders nothing."""

    bl_idname = "TPMS_TEST_MATERIALS"
    bl_label = "TPMS test materials"
    target = ""
    tally = None

    def render(self, depsgraph):
        assert depsgraph.mode == 'RENDER'
        ev = bpy.data.objects[type(self).target].evaluated_get(depsgraph)
        mesh = ev.to_mesh()
        type(self).tally = {name: n for name, n in face_materials(ev, mesh).items() if n}
        ev.to_mesh_clear()


def render_materials(obj) -> dict:
    bpy.utils.register_class(_Materials)
    sc = bpy.context.scene
    engine = sc.render.engine
    try:
        if sc.camera is None:
            sc.camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
            sc.collection.objects.link(sc.camera)
        sc.render.engine = _Materials.bl_idname
        sc.render.resolution_x = sc.render.resolution_y = 8
        _Materials.target, _Materials.tally = obj.name, None
        bpy.ops.render.render()
        return _Materials.tally
    finally:
        sc.render.engine = engine
        bpy.utils.unregister_class(_Materials)


def give(obj, mat, link):
    """The material in the surface's first slot, on its mesh or on the object."""
    obj.data.materials.append(None if link == 'OBJECT' else mat)
    if link == 'OBJECT':
        obj.material_slots[0].link = 'OBJECT'
        obj.material_slots[0].material = mat


@pytest.mark.parametrize("link", ['DATA', 'OBJECT'])
def test_the_surface_material_is_on_every_face_of_every_display_in_the_viewport_and_in_a_render(scene, link):
    obj = grown()
    give(obj, red(), link)
    for display, weld, thick in DISPLAYS:
        show(obj, display, weld, thick)
        case = (display, weld, thick)
        assert list(viewport_materials(obj)) == ["red"], (case, viewport_materials(obj))
        assert list(render_materials(obj)) == ["red"], (case, render_materials(obj))


def test_a_material_given_or_changed_after_the_display_is_set_shows_at_once(scene):
    obj = grown()
    show(obj, "MODULE", True, True)
    assert list(viewport_materials(obj)) == [None]  # the designer has none yet
    obj.data.materials.append(red())
    assert list(viewport_materials(obj)) == ["red"]
    blue = bpy.data.materials.new("blue")
    obj.material_slots[0].material = blue
    assert list(viewport_materials(obj)) == ["blue"]
    obj.data.materials.append(red("second"))  # a second slot: the surface uses the first
    assert list(viewport_materials(obj)) == ["blue"]
    obj.data.materials.clear()
    assert list(viewport_materials(obj)) == [None]


@pytest.mark.parametrize("what, thick", [("MODULE", True), ("LATTICE", False)])
def test_bake_carries_the_surface_material(scene, what, thick):
    obj = grown(use_solidify=thick, thickness=0.04)
    give(obj, red(), 'OBJECT')
    before = set(bpy.data.objects)
    assert bpy.ops.tpms.bake(what=what) == {'FINISHED'}
    (baked,) = set(bpy.data.objects) - before
    assert [s.material.name for s in baked.material_slots] == ["red"]
    assert list(viewport_materials(baked)) == ["red"]


@pytest.mark.parametrize("display, weld, thick, link", [
    ("PATCH", False, False, 'DATA'), ("PATCH", False, True, 'DATA'), ("MODULE", False, True, 'DATA'),
    ("MODULE", True, False, 'DATA'), ("PATCH", False, True, 'OBJECT')])
def test_convert_carries_the_surface_material_and_the_surface_keeps_it(scene, display, weld, thick, link):
    obj = grown()
    give(obj, red(), link)
    show(obj, display, weld, thick)
    name = obj.name
    bpy.ops.object.convert(target='MESH')
    bpy.context.view_layer.update()  # the depsgraph handler repairs the surface
    obj, converted = bpy.data.objects[name], bpy.data.objects[f"{name} converted"]
    assert [s.material.name for s in converted.material_slots if s.material] == ["red"]
    assert list(viewport_materials(converted)) == ["red"]
    # the surface still shows it, from its first slot (Convert gives it the evaluated mesh's slots)
    assert obj.material_slots[0].material.name == "red" and list(viewport_materials(obj)) == ["red"]


def test_recorded_stages_are_in_the_surface_material(scene):
    obj = add_surface(cell="P", mode="SOAP")
    obj.data.materials.append(red())
    obj.tpms.record_stages, obj.tpms.record_every, obj.tpms.display = True, 1, "MODULE"
    assert bpy.ops.tpms.grow(steps=20) == {'FINISHED'}
    stages = bpy.data.collections[f"{obj.name} Stages"].objects
    assert len(stages) >= 1
    for stage in stages:
        assert [s.material.name for s in stage.material_slots] == ["red"]
        assert list(viewport_materials(stage)) == ["red"]


def material_render(tmp_path, engine) -> np.ndarray:
    """A small picture of the scene: Cycles (4 samples), or Workbench coloured by material, flat."""
    if engine == 'CYCLES':
        return render(tmp_path, engine, "cycles", samples=4, size=(64, 48))
    sc = bpy.context.scene
    r = sc.render
    r.engine = 'BLENDER_WORKBENCH'
    r.resolution_x, r.resolution_y, r.resolution_percentage = 64, 48, 100
    r.image_settings.file_format = 'PNG'
    r.filepath = str(tmp_path / "workbench.png")
    sc.view_settings.view_transform = 'Standard'
    sc.display.shading.light, sc.display.shading.color_type = 'FLAT', 'MATERIAL'
    sc.display.shading.background_type = 'WORLD'
    assert bpy.ops.render.render(write_still=True) == {'FINISHED'}
    return load_png(r.filepath)


@pytest.mark.parametrize("engine, weld, thick", [('BLENDER_WORKBENCH', True, False), ('BLENDER_WORKBENCH', False, True),
                                                 ('CYCLES', True, True)])
def test_a_red_surface_renders_red_welded_and_thick(scene, tmp_path, engine, weld, thick):
    obj = grown()
    obj.data.materials.append(red())
    show(obj, "MODULE", weld, thick)
    a = obj.tpms.size
    frame((-a / 2,) * 3, (a / 2,) * 3)
    img = material_render(tmp_path, engine)
    structure = img[~background_mask(img)]
    assert len(structure) > 0.1 * img.shape[0] * img.shape[1]
    if engine == 'CYCLES':  # lit, shadowed and noisy: red on the whole, well above green and blue
        r, g, b = structure.mean(axis=0)
        assert r > 2 * g and r > 2 * b, (r, g, b)
        return
    # the surface's pixels are red (the default grey where the material is lost); the rest are its
    # anti-aliased edges, blended with the grey world (measured: 83 % and 84 % red)
    assert reddish(structure).mean() > 0.6, structure.mean(axis=0)


def reddish(pixels) -> np.ndarray:
    """Pixels of the red material, lit: red well above equal green and blue."""
    r, g, b = pixels.T
    return (g < 0.4 * r) & (np.abs(g - b) < 0.02)


@pytest.mark.parametrize("colours, expected", [("SURFACE", "red"), ("SIDES", "sides")])
def test_the_presentation_render_uses_the_surface_material_unless_the_side_colours_are_asked_for(
        scene, tmp_path, colours, expected):
    obj = grown()
    obj.data.materials.append(red())
    path = tmp_path / "picture.png"
    assert bpy.ops.tpms.render_presentation(filepath=str(path), engine='WORKBENCH', resolution=(64, 48),
                                            colours=colours) == {'FINISHED'}
    img = load_png(path)
    structure = img[~background_mask(img, 0.1)]
    r, g, b = structure.T
    terracotta = (g > b + 0.05) & (r > g + 0.05)  # the first side colour (Workbench shows one colour)
    # measured: 81 % red and no terracotta; 80 % terracotta and no red (the rest: edges, cavity shading)
    if expected == "red":
        assert reddish(structure).mean() > 0.6 and terracotta.mean() < 0.02
    else:
        assert terracotta.mean() > 0.6 and reddish(structure).mean() < 0.02

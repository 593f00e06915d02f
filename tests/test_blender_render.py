"""Rendered pixels, headless (real bpy, small images): the thick live stack renders as its baked
solid does (no black inner shell), a lattice renders whole (no fallback at render), and the
presentation render writes a framed, non-blank PNG and leaves the user's scene as it was."""

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import add_surface, ext, extension, scene  # noqa: F401
from mathutils import Vector

SIZE = (160, 120)


def grown(cell="P", display="MODULE", **props):
    obj = add_surface(cell=cell, mode="SOAP")
    obj.tpms.display = display
    for key, value in props.items():
        setattr(obj.tpms, key, value)
    assert bpy.ops.tpms.grow(steps=200) == {'FINISHED'}
    return obj


def load_png(path) -> np.ndarray:
    """(h, w, 3) float RGB of a PNG, top row first."""
    return load_rgba(path)[:, :, :3]


def frame(lo, hi, view=Vector((1.0, -1.35, 0.95)), ortho=False):
    """A camera in the current scene framing the box (lo, hi) from ``view``; a sun light; a grey world."""
    presentation = ext("operators.presentation")
    sc = bpy.context.scene
    data = bpy.data.cameras.new("test camera")
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = Vector(((lo + hi) / 2).tolist())
    view = view.normalized()
    if ortho:
        data.type, data.ortho_scale = 'ORTHO', float(np.max(hi - lo)) * 1.1
        distance = float(np.linalg.norm(hi - lo)) * 2
    else:
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        distance = presentation.framing_distance(corners, data, *SIZE)[0]
    data.clip_start, data.clip_end = distance * 1e-3, distance * 10
    cam = bpy.data.objects.new("test camera", data)
    cam.matrix_world = presentation._look_at(centre + view * distance, centre)
    sc.collection.objects.link(cam)
    sc.camera = cam
    sun = bpy.data.objects.new("test sun", bpy.data.lights.new("test sun", 'SUN'))
    sun.data.energy = 3.0
    sun.matrix_world = presentation._look_at(centre + Vector((0.4, -1.0, 1.3)) * distance, centre)
    sc.collection.objects.link(sun)
    sc.world = bpy.data.worlds.new("test world")
    sc.world.color = (0.5, 0.5, 0.5)  # the world's colour without nodes (Workbench and Cycles)


def render(tmp_path, engine, name, samples=4, size=SIZE) -> np.ndarray:
    sc = bpy.context.scene
    r = sc.render
    r.engine = engine
    r.resolution_x, r.resolution_y, r.resolution_percentage = *size, 100
    r.image_settings.file_format = 'PNG'
    r.filepath = str(tmp_path / f"{name}.png")
    sc.view_settings.view_transform = 'Standard'
    if engine == 'CYCLES':
        sc.cycles.device, sc.cycles.samples, sc.cycles.use_denoising = 'CPU', samples, False
        sc.cycles.seed = 1
    else:
        sc.display.shading.light, sc.display.shading.color_type = 'STUDIO', 'SINGLE'
        sc.display.shading.background_type = 'WORLD'
    assert bpy.ops.render.render(write_still=True) == {'FINISHED'}
    return load_png(r.filepath)


def background_mask(img: np.ndarray, tolerance=0.03) -> np.ndarray:
    """Pixels of the background colour (the corner's)."""
    return np.abs(img - img[0, 0]).max(axis=2) <= tolerance


def luminance(img):
    return img @ np.array([0.2126, 0.7152, 0.0722])


@pytest.mark.parametrize("engine", ['BLENDER_WORKBENCH', 'CYCLES'])
def test_the_thick_live_stack_renders_as_its_baked_solid_with_no_black_inner_shell(scene, tmp_path, engine):
    obj = grown(use_solidify=True, thickness=0.04 * 2.0)
    a = obj.tpms.size
    obj.tpms.thickness = 0.04 * a
    frame((-a / 2,) * 3, (a / 2,) * 3)
    live = render(tmp_path, engine, "live")
    assert bpy.ops.tpms.bake() == {'FINISHED'}
    (solid,) = [o for o in bpy.data.objects if o.name.endswith("module solid")]
    obj.hide_render = True
    baked = render(tmp_path, engine, "baked")
    structure = ~background_mask(baked)
    assert 0.1 < structure.mean() < 0.9  # the module is in the picture
    assert np.array_equal(structure, ~background_mask(live)) or \
        (structure ^ ~background_mask(live)).mean() < 0.002  # the same silhouette
    dark_live = (luminance(live) < 0.08) & structure
    dark_baked = (luminance(baked) < 0.08) & structure
    # no region renders near-black on the live stack where the baked solid does not
    assert (dark_live & ~dark_baked).sum() <= 0.002 * structure.sum()
    difference = np.abs(live - baked).mean()
    assert difference < (0.002 if engine == 'BLENDER_WORKBENCH' else 0.01), difference  # measured 1e-5, 5e-4
    del solid


def test_a_4x4x4_lattice_renders_whole_with_16_module_columns_in_an_axis_view(scene, tmp_path, monkeypatch):
    """The render path never falls back: seen along z (orthographic, framing exactly the lattice's
    4a x 4a), the 64 modules stand in 16 columns; every column's square is covered alike and at
    least as much as the one module's square (more: the modules behind fill the corners a lone
    module leaves open), so the lattice covers over 16 times the module's pixels.  (The thesis's
    coarse net keeps the 64 modules quick to render.)"""
    obj = add_surface(cell="P", mode="THESIS")
    assert bpy.ops.tpms.grow(steps=1000) == {'FINISHED'}
    obj.tpms.lattice_x = obj.tpms.lattice_y = obj.tpms.lattice_z = 4
    a = obj.tpms.size
    monkeypatch.setitem(ext("operators.display").VIEW_FACE_LIMIT, False, 48 * len(obj.data.polygons) * 2)
    sc = bpy.context.scene
    frame((-a / 2, -a / 2, -a / 2), (3.5 * a, 3.5 * a, 3.5 * a), view=Vector((0.0, 0.0, 1.0)), ortho=True)
    sc.camera.data.ortho_scale = 4 * a
    side = 256

    def coverage(name):
        sc.render.resolution_x = sc.render.resolution_y = side
        img = render(tmp_path, 'BLENDER_WORKBENCH', name, size=(side, side))
        covered = ~background_mask(img, 0.15)
        return covered.reshape(4, side // 4, 4, side // 4).mean(axis=(1, 3))  # per module square

    obj.tpms.display = 'MODULE'
    one = coverage("module")
    obj.tpms.display = 'LATTICE'
    assert obj.tpms.display_effective == 'MODULE'  # the viewport shows one module ...
    many = coverage("lattice")
    module_square = one.max()
    assert module_square > 0.3 and np.sort(one.ravel())[-2] < 0.05 * module_square  # one square only
    assert many.min() >= module_square and many.max() - many.min() < 0.02 * many.max()  # ... a render all 16
    assert many.sum() / one.sum() >= 16


def scene_state():
    sc = bpy.context.scene
    return (sorted(o.name for o in bpy.data.objects), sorted(o.name for o in sc.objects), sc.camera,
            sc.world, sorted(s.name for s in bpy.data.scenes), sorted(w.name for w in bpy.data.worlds),
            sorted(c.name for c in bpy.data.cameras), sorted(m.name for m in bpy.data.materials),
            sorted(lt.name for lt in bpy.data.lights), len(bpy.data.node_groups))


@pytest.mark.parametrize("engine, cell, display, extra", [
    ('CYCLES', "P", "MODULE", {}),
    ('WORKBENCH', "D", "LATTICE", {"use_solidify": True}),
    ('WORKBENCH', "P", "PATCH", {"struts": True}),
])
def test_the_presentation_render_writes_a_framed_png_and_leaves_the_scene_as_it_was(scene, tmp_path, engine,
                                                                                     cell, display, extra):
    struts = extra.pop("struts", False)
    obj = grown(cell, display, **extra)
    user_cam = bpy.data.objects.new("user camera", bpy.data.cameras.new("user camera"))
    bpy.context.scene.collection.objects.link(user_cam)
    bpy.context.scene.camera = user_cam
    bpy.context.scene.world = bpy.data.worlds.new("user world")
    before = scene_state()
    path = tmp_path / "picture.png"
    assert bpy.ops.tpms.render_presentation(filepath=str(path), engine=engine, resolution=SIZE, samples=4,
                                            struts=struts) == {'FINISHED'}
    assert scene_state() == before and bpy.context.scene.camera == user_cam
    assert obj.tpms.is_surface and len(obj.modifiers) == 1
    img = load_png(path)
    assert img.shape == (SIZE[1], SIZE[0], 3)
    structure = ~background_mask(img, 0.1)  # the world is uniform; 0.1 passes few-sample noise
    rows, cols = np.flatnonzero(structure.any(axis=1)), np.flatnonzero(structure.any(axis=0))
    # not blank, and framed: the structure spans most of the frame's height or width, touching no edge
    assert structure.mean() > 0.08
    assert max((rows[-1] - rows[0] + 1) / SIZE[1], (cols[-1] - cols[0] + 1) / SIZE[0]) > 0.6
    assert rows[0] > 0 and cols[0] > 0 and rows[-1] < SIZE[1] - 1 and cols[-1] < SIZE[0] - 1
    # the two labyrinths are coloured apart: both colours are on the picture
    colours = img[structure]
    warm = (colours[:, 0] > colours[:, 2] + 0.05).mean()
    cool = (colours[:, 2] > colours[:, 0] + 0.05).mean()
    if engine == 'CYCLES':  # (Workbench shows one colour)
        assert warm > 0.05 and cool > 0.05, (warm, cool)


def test_presentation_render_refuses_bad_input_in_one_line(scene, tmp_path, monkeypatch):
    obj = grown()
    before = scene_state()
    with pytest.raises(RuntimeError, match="folder does not exist"):
        bpy.ops.tpms.render_presentation(filepath=str(tmp_path / "no" / "x.png"))
    monkeypatch.setattr(ext("operators.presentation"), "STRUT_FACE_LIMIT", 1000)
    with pytest.raises(RuntimeError, match="struts .* as tubes"):
        bpy.ops.tpms.render_presentation(filepath=str(tmp_path / "x.png"), struts=True)
    assert scene_state() == before and "struts" in obj.tpms.status and not (tmp_path / "x.png").exists()
    # the default path, "//tpms.png", in a file never saved: refused, not written into the working folder
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.render_presentation(engine='WORKBENCH', resolution=(16, 16), samples=1)
    assert "//tpms.png is in the .blend's folder (//), and this file has not been saved" in str(info.value)
    assert len(str(info.value).strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


def test_a_picture_the_disk_cuts_short_is_refused_and_the_earlier_one_kept(scene, tmp_path):
    """A full disk (here a file-size limit) leaves the renderer's PNG short while it reports success:
    the picture is checked before it replaces the file there."""
    import resource
    import signal

    obj = grown()
    path = tmp_path / "picture.png"
    path.write_bytes(b"the designer's earlier picture")
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails, it does not kill
    resource.setrlimit(resource.RLIMIT_FSIZE, (2000, hard))
    try:
        with pytest.raises(RuntimeError, match=r"picture for .*picture.png is damaged: it (is cut short|is no PNG)"):
            bpy.ops.tpms.render_presentation(filepath=str(path), engine='WORKBENCH', resolution=SIZE)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, previous)
    assert path.read_bytes() == b"the designer's earlier picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["picture.png"]  # no temporary left
    assert "damaged" in obj.tpms.status
    assert bpy.ops.tpms.render_presentation(filepath=str(path), engine='WORKBENCH', resolution=SIZE) == {'FINISHED'}
    assert load_png(path).shape == (SIZE[1], SIZE[0], 3)


def load_rgba(path) -> np.ndarray:
    """(h, w, 4) float RGBA of a PNG, top row first."""
    img = bpy.data.images.load(str(path))
    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[::-1]


class Cameras(list):
    """The presentation cameras as each render starts (a render_pre handler): where each looks, its
    kind, and where the 8 corners of a given world box fall in its frame (0..1 inside)."""

    def __init__(self, corners=()):
        super().__init__()
        self.corners = [Vector(c) for c in corners]

    def __call__(self, sc, *args):
        from bpy_extras.object_utils import world_to_camera_view

        cam = sc.camera
        self.append({"scene": sc.name, "direction": -Vector(cam.matrix_world.col[2][:3]).normalized(),
                     "type": cam.data.type, "data": cam.data.name,
                     "frame": [tuple(world_to_camera_view(sc, cam, c)) for c in self.corners]})


@pytest.fixture
def cameras():
    seen = Cameras()
    bpy.app.handlers.render_pre.append(seen)
    yield seen
    bpy.app.handlers.render_pre.remove(seen)


def rendered_corners(obj) -> np.ndarray:
    """The 8 world corners of the box around what ``obj`` renders: its baked module (the render's
    realized geometry) with the surface's later modifiers, evaluated as a plain mesh."""
    later = [m for m in obj.modifiers if m.name != ext("operators.stack").MODIFIER_NAME]
    assert bpy.ops.tpms.bake(what='MODULE') == {'FINISHED'}
    (baked,) = [o for o in bpy.data.objects if o.name == f"{obj.name} module"]
    for m in later:
        copy = baked.modifiers.new(m.name, m.type)
        for name in ("deform_method", "deform_axis", "angle", "count", "relative_offset_displace"):
            if hasattr(m, name):
                setattr(copy, name, getattr(m, name))
    ev = baked.evaluated_get(bpy.context.evaluated_depsgraph_get())
    co = np.array([ev.matrix_world @ v.co for v in ev.data.vertices])
    bpy.data.objects.remove(baked)
    lo, hi = co.min(axis=0), co.max(axis=0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def test_the_presentation_camera_frames_a_twist_and_an_array_after_the_stack(scene, tmp_path, cameras):
    """A Simple Deform twist and an Array of 3 after the stack: the camera frames the twisted row,
    not the bare module (whose frame the row leaves on both sides)."""
    obj = grown()
    twist = obj.modifiers.new("Twist", 'SIMPLE_DEFORM')
    twist.deform_method, twist.deform_axis, twist.angle = 'TWIST', 'Z', np.pi / 2
    row = obj.modifiers.new("Row", 'ARRAY')
    row.count = 3
    cameras.corners = [Vector(c) for c in rendered_corners(obj)]
    extent = np.ptp(np.array(cameras.corners), axis=0)
    assert extent[0] > 2.5 * obj.tpms.size  # the row: three modules along x
    before = scene_state()
    for view in ("THREE_QUARTER", "FRONT", "TOP", "AXONOMETRIC"):
        chosen = {} if view == "THREE_QUARTER" else {"view": view}  # the default view first
        assert bpy.ops.tpms.render_presentation(filepath=str(tmp_path / f"{view}.png"), engine='CYCLES',
                                                resolution=SIZE, samples=1, **chosen) == {'FINISHED'}
        frame = np.array(cameras[-1]["frame"])
        assert (frame[:, :2] >= 0).all() and (frame[:, :2] <= 1).all(), (view, frame)  # all in the frame
        assert np.ptp(frame[:, :2], axis=0).max() > 0.75, (view, frame)  # and filling it, not lost in it
        assert (frame[:, 2] > 0).all()  # in front of the camera
    assert scene_state() == before and [m.name for m in obj.modifiers][1:] == ["Twist", "Row"]
    structure = ~background_mask(load_png(tmp_path / "FRONT.png"), 0.15)
    rows, cols = np.flatnonzero(structure.any(axis=1)), np.flatnonzero(structure.any(axis=0))
    assert cols[0] > 0 and cols[-1] < SIZE[0] - 1 and rows[0] > 0 and rows[-1] < SIZE[1] - 1  # nothing cropped


def test_each_presentation_view_looks_its_own_way_and_the_scene_camera_is_the_designers(scene, tmp_path, cameras):
    obj = grown()
    sc = bpy.context.scene
    user = bpy.data.objects.new("user camera", bpy.data.cameras.new("user camera"))
    sc.collection.objects.link(user)
    user.location = (3.0 * obj.tpms.size, 0.5, 0.2)
    user.rotation_euler = (np.pi / 2, 0.0, np.pi / 2)  # looks along -x, at the surface
    sc.camera = user
    before = scene_state()
    views = ("THREE_QUARTER", "FRONT", "TOP", "AXONOMETRIC", "SCENE_CAMERA")
    for view in views:
        assert bpy.ops.tpms.render_presentation(filepath=str(tmp_path / f"{view}.png"), engine='CYCLES',
                                                resolution=(32, 24), samples=1, view=view) == {'FINISHED'}
    assert scene_state() == before and sc.camera == user
    seen = dict(zip(views, cameras))
    directions = np.array([seen[v]["direction"] for v in views])
    cosines = directions @ directions.T
    assert (cosines[~np.eye(len(views), dtype=bool)] < 0.995).all(), cosines  # five directions, 5.7° apart at least
    assert np.allclose(seen["FRONT"]["direction"], (0, 1, 0), atol=1e-6)
    assert np.allclose(seen["TOP"]["direction"], (0, 0, -1), atol=1e-6)
    assert np.allclose(seen["AXONOMETRIC"]["direction"], np.array((-1, 1, -1)) / np.sqrt(3), atol=1e-6)
    assert np.allclose(seen["SCENE_CAMERA"]["direction"], -Vector(user.matrix_world.col[2][:3]), atol=1e-6)
    assert [seen[v]["type"] for v in views] == ['PERSP', 'PERSP', 'PERSP', 'ORTHO', 'PERSP']
    assert seen["SCENE_CAMERA"]["data"] == "user camera"  # the designer's own lens


def test_the_scene_camera_view_is_refused_in_one_line_when_the_scene_has_none(scene, tmp_path):
    grown()
    assert bpy.context.scene.camera is None
    before = scene_state()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.tpms.render_presentation(filepath=str(tmp_path / "x.png"), engine='CYCLES', resolution=(32, 24),
                                         samples=1, view='SCENE_CAMERA')
    message = str(info.value).strip()
    assert "the scene has no camera" in message and len(message.splitlines()) == 1
    assert scene_state() == before and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("engine", ['CYCLES'])
def test_a_transparent_picture_is_an_rgba_png_clear_around_the_surface(scene, tmp_path, engine):
    grown()
    path = tmp_path / "clear.png"
    assert bpy.ops.tpms.render_presentation(filepath=str(path), engine=engine, resolution=SIZE, samples=4,
                                            picture='TRANSPARENT') == {'FINISHED'}
    img = load_rgba(path)
    alpha = img[..., 3]
    assert alpha[0, 0] == 0 and alpha[-1, -1] == 0  # the corners are clear
    assert 0.08 < (alpha > 0.99).mean() < 0.9  # the surface is opaque
    with open(path, "rb") as f:
        assert f.read(26)[25] == 6  # the PNG's colour type: RGBA


def test_the_picture_takes_the_background_the_side_colours_or_the_surfaces_material(scene, tmp_path):
    obj = grown()
    green = (0.0, 0.5, 0.0)
    common = dict(engine='CYCLES', resolution=SIZE, samples=4)
    yellow = dict(side_a=(0.9, 0.9, 0.0), side_b=(0.9, 0.9, 0.0))

    def picture(name, **options):
        assert bpy.ops.tpms.render_presentation(filepath=str(tmp_path / f"{name}.png"), **common,
                                                **options) == {'FINISHED'}
        img = load_png(tmp_path / f"{name}.png")
        return img, img[~background_mask(img, 0.1)]

    img, colours = picture("sides", background=green, **yellow)  # no material: the side colours
    assert np.allclose(img[0, 0], (0.0, 0.735, 0.0), atol=1.5 / 255), img[0, 0]  # linear 0.5 is sRGB 0.735
    assert (colours[:, 0] > colours[:, 2] + 0.2).mean() > 0.9  # yellow: red and green, no blue
    red = bpy.data.materials.new("designer red")
    red.diffuse_color = (0.8, 0.02, 0.02, 1.0)
    red.use_nodes = True
    red.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = red.diffuse_color
    obj.data.materials.append(red)
    before = scene_state()
    img, colours = picture("own", **yellow)
    assert scene_state() == before and obj.data.materials[0] == red  # the designer's material stays theirs
    assert (colours[:, 0] > colours[:, 1] + 0.2).mean() > 0.9  # red
    img, colours = picture("asked", colours='SIDES', **yellow)
    assert (colours[:, 1] > colours[:, 2] + 0.2).mean() > 0.9  # yellow again, though it has a material


def test_picture_presets_fill_the_options_and_shadows_change_the_picture(scene, tmp_path, cameras):
    grown()
    presentation = ext("operators.presentation")
    common = dict(engine='CYCLES', resolution=SIZE, samples=4)
    for shadows in (True, False):
        assert bpy.ops.tpms.render_presentation(filepath=str(tmp_path / f"{shadows}.png"), shadows=shadows,
                                                **common) == {'FINISHED'}
    lit, unlit = (load_png(tmp_path / f"{s}.png") for s in (True, False))
    structure = ~background_mask(unlit, 0.1)
    darker = luminance(unlit) - luminance(lit)
    assert (darker[structure] > 0.05).mean() > 0.05, (darker[structure] > 0.05).mean()  # shadows on the surface
    assert bpy.ops.tpms.render_presentation(filepath=str(tmp_path / "blue.png"), picture='BLUEPRINT',
                                            **common) == {'FINISHED'}
    blueprint = presentation.PICTURES["BLUEPRINT"]
    assert blueprint.view == 'AXONOMETRIC' and cameras[-1]["type"] == 'ORTHO'  # the preset's view
    img = load_png(tmp_path / "blue.png")
    linear = np.asarray(blueprint.background)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    assert np.allclose(img[0, 0], srgb, atol=1.5 / 255)  # the preset's background
    colours = img[~background_mask(img, 0.1)]
    assert (colours.min(axis=1) > 0.3).mean() > 0.5  # its pale sides (no terracotta)

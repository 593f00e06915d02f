"""Renders docs/p_thesis.png (the README's picture) from a growth's module.obj, headless.

    .venv/bin/python -m tpms_grower grow --out /tmp/tpms_pic && .venv/bin/python docs/make_picture.py /tmp/tpms_pic
"""

import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp())
import bpy  # noqa: E402

from tpms_grower.core.io import read_obj  # noqa: E402


def add_mesh(name, vertices, faces, colour, location=(0, 0, 0), strut=0.0):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices.tolist(), [], faces.tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    obj.color = colour
    bpy.context.collection.objects.link(obj)
    for p in mesh.polygons:
        p.use_smooth = True
    if strut:  # the springs as struts
        obj.modifiers.new("struts", "WIREFRAME").thickness = strut
    return obj


def main(folder: Path, out: Path):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    v, f = read_obj(folder / "module.obj")
    a = 2 * abs(v).max()
    v = v / a
    add_mesh("module", v, f, (0.85, 0.55, 0.25, 1), location=(-0.7, 0, 0))
    add_mesh("springs", v, f, (0.15, 0.3, 0.55, 1), location=(0.7, 0, 0), strut=0.006)
    target = bpy.data.objects.new("target", None)
    scene.collection.objects.link(target)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    cam.location = (1.2, -3.4, 2.0)
    cam.constraints.new("TRACK_TO").target = target
    cam.data.lens = 42
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "OBJECT"
    shading.show_cavity = True
    shading.show_object_outline = False
    scene.display.render_aa = "8"
    scene.render.resolution_x, scene.render.resolution_y = 1400, 560
    scene.render.film_transparent = False
    scene.world = bpy.data.worlds.new("world")
    scene.render.filepath = str(out)
    bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(__file__).with_name("p_thesis.png"))

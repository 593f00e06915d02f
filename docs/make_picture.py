"""Renders docs/tpms.png (the README's picture), headless: the P module (soap), a 2x2x2 lattice of
D (soap), the batwing's module (soap, grown here to L/a = 0.0056) and the thesis's P module as struts.

    for p in P P-thesis; do .venv/bin/python -m tpms_grower grow --preset $p --out /tmp/pic_$p; done
    .venv/bin/python docs/make_picture.py /tmp/pic_P /tmp/pic_P-thesis
"""

import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp())
import bpy  # noqa: E402

from tpms_grower.core.product.io import read_obj  # noqa: E402
from tpms_grower.core.model.settings import load_preset  # noqa: E402
from tpms_grower.core.product.simulation import Simulation  # noqa: E402
from tpms_grower.core.product.symmetry import reflect  # noqa: E402


def d_lattice():
    sim = Simulation(load_preset("D")[1])
    sim.run()
    st = sim.state
    mesh = reflect(sim.cell, st, sim.size, (2, 2, 2))
    return mesh.vertices, mesh.faces


def batwing_module():
    sim = Simulation(load_preset("BATWING")[1].with_target(0.0056))
    sim.run()
    mesh = reflect(sim.cell, sim.state, sim.size)
    return mesh.vertices, mesh.faces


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


def main(p_folder: Path, thesis_folder: Path, out: Path):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    for name, mesh, x, colour, strut in (("P", read_obj(p_folder / "module.obj"), -1.95, (0.85, 0.55, 0.25, 1), 0.0),
                                          ("D", d_lattice(), -0.65, (0.35, 0.6, 0.45, 1), 0.0),
                                          ("batwing", batwing_module(), 0.65, (0.75, 0.35, 0.45, 1), 0.0),
                                          ("struts", read_obj(thesis_folder / "module.obj"), 1.95,
                                           (0.15, 0.3, 0.55, 1), 0.006)):
        v, f = mesh
        centre = (v.max(axis=0) + v.min(axis=0)) / 2
        a = v.max(axis=0) - v.min(axis=0)
        add_mesh(name, (v - centre) / a.max(), f, colour, location=(x, 0, 0), strut=strut)
    target = bpy.data.objects.new("target", None)
    scene.collection.objects.link(target)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    cam.location = (1.6, -6.6, 3.2)
    cam.constraints.new("TRACK_TO").target = target
    cam.data.lens = 40
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "OBJECT"
    shading.show_cavity = True
    scene.display.render_aa = "8"
    scene.render.resolution_x, scene.render.resolution_y = 2000, 560
    scene.world = bpy.data.worlds.new("world")
    scene.render.filepath = str(out)
    bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), Path(__file__).with_name("tpms.png"))

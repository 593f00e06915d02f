"""Shared set-up of the Blender tests: the extension enabled from this folder in a user repository."""

import sys
from pathlib import Path
from types import SimpleNamespace

import bpy  # noqa: I001 -- bpy first: it puts Blender's own modules (addon_utils) on the path
import addon_utils
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REPO = "tpms_ext"
MODULE = f"bl_ext.{REPO}.tpms_grower"


def iterations_to_level(preset: str, levels: int) -> int:
    """How many iterations the preset's growth takes to finish its first ``levels`` levels."""
    from tpms_grower.core.model.settings import load_preset
    from tpms_grower.core.product.simulation import Simulation

    sim = Simulation(load_preset(preset)[1])
    while sim.level < levels:
        sim.step(1)
    return sim.iteration


def ext(name=""):
    """A submodule of the enabled extension (``ext("operators.registry")``)."""
    return sys.modules[MODULE + ("." + name if name else "")]


@pytest.fixture(scope="module")
def extension(tmp_path_factory):
    folder = tmp_path_factory.mktemp("repo")
    (folder / "tpms_grower").symlink_to(ROOT, target_is_directory=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    repo = bpy.context.preferences.extensions.repos.new(
        name=REPO, module=REPO, custom_directory=str(folder), source='USER')
    addon_utils.enable(MODULE, default_set=True, handle_error=None)
    assert MODULE in bpy.context.preferences.addons
    yield ext()
    addon_utils.disable(MODULE, default_set=True, handle_error=None)
    bpy.context.preferences.extensions.repos.remove(repo)  # bpy 4.2.0's exit crash after it: see conftest.py


@pytest.fixture
def scene(extension):
    bpy.ops.wm.read_homefile(use_empty=True)
    yield extension
    for session in list(ext("operators.grow").RUNNING):
        session.end(bpy.context)


def add_surface(cell="P", mode="THESIS", **kw):
    """A new surface (thesis mode unless asked: its iterations are cheap and many)."""
    assert bpy.ops.tpms.add_surface(cell=cell, mode=mode, **kw) == {'FINISHED'}
    return bpy.context.active_object


def mesh_positions(obj) -> np.ndarray:
    out = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.attributes["position"].data.foreach_get("vector", out)
    return out.reshape(-1, 3)


def evaluated_faces(obj) -> int:
    """Faces of the evaluated stack: realized mesh faces plus the faces of every instance."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    faces = len(ev.data.polygons) if ev.data is not None else 0
    for inst in dg.object_instances:
        if inst.is_instance and inst.parent is not None and inst.parent.original == obj:
            faces += len(inst.object.data.polygons)
    return faces


def evaluated_positions(obj) -> np.ndarray:
    """(n, 3) float32 vertex positions of the object's evaluated (realized) mesh."""
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


def realized_faces(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    mesh = ev.to_mesh()
    counts = len(mesh.polygons), len(mesh.vertices)
    ev.to_mesh_clear()
    return counts


class Event(SimpleNamespace):
    """What ``modal()`` reads of a Blender event."""

    def __init__(self, type, value='PRESS'):
        super().__init__(type=type, value=value, shift=False, ctrl=False, alt=False, oskey=False)


class Reports(list):
    def __call__(self, level, message):
        self.append((set(level), message))

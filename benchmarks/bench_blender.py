"""Blender tick cost without the solver: mesh write + stack evaluation, at 1k, 10k and 100k particles,
for each display level (patch, module, lattice 2x2x2), live (instances) and welded (realized, seams
merged).  Prints a Markdown table.

    .venv/bin/python benchmarks/bench_blender.py

The patch is synthetic (a triangulated square of the P cell's orthoscheme in the plane x = a/4, its
sides on the four mirrors), so that 100k particles need no growth.  "move" is the usual tick
(positions change, topology kept); "topology" a tick after a growth pass (patch topology rebuilt and,
when welded, the seam map too).  "shown" is the level after the face-count fallback.
"""

import importlib
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tpms-bench-"))

import bpy  # noqa: E402,I001
import addon_utils  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODULE = "bl_ext.tpms_bench.tpms_grower"


def enable():
    folder = Path(tempfile.mkdtemp(prefix="tpms-bench-repo-"))
    (folder / "tpms_grower").symlink_to(ROOT, target_is_directory=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.context.preferences.extensions.repos.new(name="tpms_bench", module="tpms_bench",
                                                 custom_directory=str(folder), source='USER')
    addon_utils.enable(MODULE, default_set=True, handle_error=None)
    return sys.modules[MODULE]


def synthetic_state(ext, n_side: int, size: float):
    cells = sys.modules[MODULE + ".core.model.cells"]
    state_mod = sys.modules[MODULE + ".core.model.state"]
    cell = cells.load_cell("P")
    y, z = np.meshgrid(np.linspace(0, 0.25, n_side), np.linspace(0.25, 0.5, n_side), indexing="ij")
    pos = np.stack([np.full(y.size, 0.25), y.ravel(), z.ravel()], axis=1)
    idx = np.arange(y.size).reshape(n_side, n_side)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)
    eps = 1e-12
    on_faces = np.zeros(len(pos), np.int64)
    for name, hit in (("OFE", pos[:, 1] < eps), ("OFV", np.abs(pos[:, 1] - pos[:, 0]) < eps),
                      ("OEV", np.abs(pos[:, 2] - pos[:, 0]) < eps), ("FEV", np.abs(pos[:, 2] - 0.5) < eps)):
        on_faces[hit] |= 1 << cell.face_index(name)
    springs = state_mod.edges_of(tris)
    n = len(pos)
    state = state_mod.NetState(positions=pos * size, velocities=np.zeros((n, 3)), kind=np.zeros(n, np.int8),
                               constraint=np.full(n, -1, np.int32), on_faces=on_faces,
                               on_segments=np.zeros(n, np.int64), triangles=tris, springs=springs,
                               rest_lengths=np.ones(len(springs)))
    return SimpleNamespace(state=state, cell=cell, size=size, settings=SimpleNamespace(cell="P"))


def evaluate(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    obj.evaluated_get(dg)


def best(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000 * min(times)


def main():
    ext = enable()
    registry = sys.modules[MODULE + ".operators.registry"]
    stack = sys.modules[MODULE + ".operators.stack"]
    size = 2.0
    rows = []
    cache = importlib.import_module(MODULE + ".operators.cache")
    for label, n_side in (("1k", 32), ("2.6k", 51), ("10k", 100), ("100k", 316)):
        sim = synthetic_state(ext, n_side, size)
        mesh = bpy.data.meshes.new("bench")
        obj = bpy.data.objects.new("bench", mesh)
        bpy.context.collection.objects.link(obj)
        obj.tpms.is_surface = True
        obj.tpms.size = size
        registry.remember(registry.ensure_uid(obj), sim)  # what the operators would have cached
        registry.write(obj, sim, force_topology=True)
        obj.tpms.lattice_x = obj.tpms.lattice_y = obj.tpms.lattice_z = 2
        rng = np.random.default_rng(0)
        base = sim.state.positions.copy()
        for display in ("PATCH", "MODULE", "LATTICE"):
            for welded in (False, True):
                obj.tpms.display = display
                obj.tpms.weld = welded
                shown = stack.update_stack(obj, len(sim.state.triangles))
                evaluate(obj)
                assert len(mesh.vertices) == len(base)  # still the synthetic patch

                def move():
                    sim.state.positions = base + rng.normal(0, 1e-6, base.shape)
                    registry.write(obj, sim)
                    stack.update_stack(obj, len(sim.state.triangles))
                    evaluate(obj)

                def topology():
                    cache.put(obj.tpms.uid, "welded", None)  # the seam map is rebuilt too (core.symmetry.reflect)
                    registry.write(obj, sim, force_topology=True)
                    stack.update_stack(obj, len(sim.state.triangles))
                    evaluate(obj)

                repeat = 3 if n_side > 200 else 5
                t_write = best(lambda: registry.write(obj, sim), repeat)
                rows.append((label, len(base), len(sim.state.triangles), display.lower(),
                             "welded" if welded else "live", shown.lower(), t_write, best(move, repeat),
                             best(topology, repeat)))
                print(*rows[-1], file=sys.stderr)
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(mesh)
    print(f"Blender tick without the solver (bpy {bpy.app.version_string}, Python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} cores); best of 3-5, ms\n")
    print("| particles | patch faces | display | stack | shown | mesh write | tick (move) | tick (topology) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} ({r[1]:,}) | {r[2]:,} | {r[3]} | {r[4]} | {r[5]} | {r[6]:.2f} | {r[7]:.2f} | {r[8]:.2f} |")


if __name__ == "__main__":
    main()

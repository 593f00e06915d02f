"""Bake throughput and peak memory: the default P (soap, grown in Blender) baked as the module, a
2x2x2 and a 3x3x3 lattice, bare, with struts, and with thickness (the closed solid).  Prints a
Markdown table.

    .venv/bin/python benchmarks/bench_bake.py

Each case runs in a process of its own (so its peak is its own): the surface is grown, then the
process's peak resident memory is reset (``/proc/self/clear_refs``, Linux) and ``tpms.bake`` runs.
"peak bytes per face" is (peak RSS during the bake - RSS before it) / faces baked, so it counts
numpy's arrays and Blender's new mesh together; "faces per s" is faces baked / the operator's wall
time.  Targets: >= 1 M faces/s and <= 250 bytes per face.
"""

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = [(what, counts, struts, thick) for what, counts in (("MODULE", 1), ("LATTICE", 2), ("LATTICE", 3))
         for struts, thick in ((False, False), (True, False), (False, True))]


def status(key: str) -> int:
    """A /proc/self/status figure in bytes."""
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(key)


def child(what: str, n: int, struts: bool, thick: bool) -> dict:
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tpms-bench-"))
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import bpy  # noqa: I001

    from bench_blender import MODULE, enable

    enable()
    bpy.ops.tpms.add_surface(cell="P", mode="SOAP")
    obj = bpy.context.active_object
    bpy.ops.tpms.grow(steps=200)
    assert sys.modules[MODULE + ".operators.registry"].cached(obj).finished
    props = obj.tpms
    props.bake_what, props.bake_struts = what, struts
    props.lattice_x = props.lattice_y = props.lattice_z = n
    props.use_solidify, props.thickness = thick, 0.01 * props.size
    before = set(bpy.data.objects)
    import gc

    gc.collect()
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # resets the peak (VmHWM) to the current RSS
    rss = status("VmRSS")
    started = time.perf_counter()
    assert bpy.ops.tpms.bake() == {'FINISHED'}
    seconds = time.perf_counter() - started
    peak = status("VmHWM")
    made = set(bpy.data.objects) - before
    faces = sum(len(o.data.polygons) for o in made)
    edges = sum(len(o.data.edges) for o in made if len(o.data.polygons) == 0)
    return {"what": what, "n": n, "struts": struts, "thick": thick, "patch": len(obj.data.polygons),
            "faces": faces, "strut_edges": edges, "seconds": seconds, "peak": peak - rss,
            "bpy": bpy.app.version_string}


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--case":
        what, n, struts, thick = sys.argv[2].split(",")
        print(json.dumps(child(what, int(n), struts == "1", thick == "1")))
        return
    rows = []
    for what, n, struts, thick in CASES:
        out = subprocess.run([sys.executable, __file__, "--case", f"{what},{n},{int(struts)},{int(thick)}"],
                             capture_output=True, text=True, check=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        print(rows[-1], file=sys.stderr)
    print(f"Bake of the default P (bpy {rows[0]['bpy']}, Python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} cores); patch {rows[0]['patch']:,} triangles, thickness 0.01 a\n")
    print("| bake | struts | thickness | faces | strut edges | s | faces per s | peak MB | peak bytes per face |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        label = "module" if r["what"] == "MODULE" else f"lattice {r['n']}x{r['n']}x{r['n']}"
        print(f"| {label} | {'yes' if r['struts'] else 'no'} | {'yes' if r['thick'] else 'no'} | {r['faces']:,} | "
              f"{r['strut_edges']:,} | {r['seconds']:.2f} | {r['faces'] / r['seconds'] / 1e6:.2f} M | "
              f"{r['peak'] / 2**20:.0f} | {r['peak'] / r['faces']:.0f} |")


if __name__ == "__main__":
    main()

"""The presentation render's wall time at its defaults (800x600; Cycles 12 samples, denoised), on
the default P and D modules, Cycles and Workbench, through the operator; and the whole command line
``grow --render`` (growth, Blender start-up, render).  Prints a Markdown table.

    .venv/bin/python benchmarks/bench_render.py

Target: a PNG at the default settings in <= 60 s on the 2-core VM.
"""

import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tpms-bench-"))

import bpy  # noqa: E402,I001

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_blender import ROOT, enable  # noqa: E402


def main():
    enable()
    out = Path(tempfile.mkdtemp(prefix="tpms-bench-render-"))
    rows = []
    for cell in ("P", "D"):
        bpy.ops.wm.read_homefile(use_empty=True)
        bpy.ops.tpms.add_surface(cell=cell, mode="SOAP")
        obj = bpy.context.active_object
        bpy.ops.tpms.grow(steps=200)
        for engine in ("CYCLES", "WORKBENCH"):
            started = time.perf_counter()
            assert bpy.ops.tpms.render_presentation(filepath=str(out / f"{cell}-{engine}.png"),
                                                    engine=engine) == {'FINISHED'}
            rows.append((f"operator, {cell} module", engine.lower(), len(obj.data.polygons) * 48,
                         time.perf_counter() - started))
            print(rows[-1], file=sys.stderr)
    started = time.perf_counter()
    subprocess.run([str(ROOT / "tpms"), "grow", "--render", str(out / "cli.png"), "--out", str(out / "cli")],
                   check=True, capture_output=True)
    rows.append(("grow --render (P, growth and start-up included)", "cycles", rows[0][2],
                 time.perf_counter() - started))
    print(f"Presentation render at its defaults (bpy {bpy.app.version_string}, Python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} cores)\n")
    print("| what | engine | faces | s |")
    print("|---|---|---:|---:|")
    for what, engine, faces, seconds in rows:
        print(f"| {what} | {engine} | {faces:,} | {seconds:.1f} |")


if __name__ == "__main__":
    main()

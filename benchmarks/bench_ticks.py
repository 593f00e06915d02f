"""Live-growth tick times in soap mode: every tick of a viewport run of P default and P-fine, for the
module and the 2x2x2 lattice display, with the default time budget (30 ms).  Prints a Markdown table
of the median and the largest tick, the largest Newton iteration (refactorization) and the largest
remeshing iteration, so the target -- no tick longer than 2x the budget or one Newton iteration,
whichever is larger -- can be read off.

    .venv/bin/python benchmarks/bench_ticks.py [--100k]   (--100k: also P-fine carried on to ~120 000 particles)
"""

import json
import os
import platform
import sys
import tempfile
import time
from types import SimpleNamespace

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tpms-ticks-"))

import bpy  # noqa: E402,I001
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from bench_blender import MODULE, enable  # noqa: E402


# P-fine's schedule carried on two more halvings: about 120 000 particles in the patch
LEVELS_100K = "0.3584, 0.1792, 0.0896, 0.0448, 0.0224, 0.0112, 0.0056, 0.0028, 0.0014, 0.0008"


def run(preset: str, display: str, levels: str = ""):
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.tpms.add_surface(cell="P", mode="SOAP", display=display)
    obj = bpy.context.active_object
    bpy.ops.tpms.preset_apply(name=preset)
    obj.tpms.display = display
    if levels:
        obj.tpms.length_levels = levels
        # every level remeshed: 0.0014 -> 0.0008 is no halving, so none is subdivided (P-fine's last two are)
        extra = json.loads(obj.tpms.extra_settings or "{}")
        extra.pop("subdivided_levels", None)
        obj.tpms.extra_settings = json.dumps(extra) if extra else ""
        preset = f"{preset}, levels to {levels.split(',')[-1].strip()}"
    grow = sys.modules[MODULE + ".operators.grow"]
    session = grow.GrowSession(bpy.context, obj, timed=True)
    sim = session.sim
    iteration_times, kinds = [], []
    step = type(sim).step

    def timed_step(self, n=1):  # one iteration's time, and whether it remeshed (any of the level's remeshing steps)
        remeshing = self.level_iteration < len(self.engine.remesh_stages(self))
        started = time.perf_counter()
        done = step(self, n)
        iteration_times.append(time.perf_counter() - started)
        kinds.append(remeshing)
        return done

    type(sim).step = timed_step
    ticks = []
    try:
        while not session.sim.finished:
            started = time.perf_counter()
            result = session.tick()
            ticks.append(time.perf_counter() - started)
            if result in ('STOPPED', 'FINISHED'):
                break
    finally:
        type(sim).step = step
    budget = obj.tpms.time_budget / 1000
    newton = max((t for t, r in zip(iteration_times, kinds) if not r), default=0.0)
    remesh = max((t for t, r in zip(iteration_times, kinds) if r), default=0.0)
    return (preset, display.lower(), session.sim.state.particle_count, len(ticks), 1000 * np.median(ticks),
            1000 * max(ticks), 1000 * newton, 1000 * remesh, 1000 * max(2 * budget, newton))


def main():
    enable()
    rows = [run(p, d) for p in ("P", "P-fine") for d in ("MODULE", "LATTICE")]
    if "--100k" in sys.argv:
        rows.append(run("P-fine", "MODULE", LEVELS_100K))
    print(f"Soap-mode live ticks (bpy {bpy.app.version_string}, Python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} cores); time budget 30 ms; ms\n")
    print("| preset | display | particles | ticks | median tick | largest tick | largest Newton iteration | "
          "largest remeshing iteration | target: max(2x budget, Newton) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:,} | {r[3]} | {r[4]:.1f} | {r[5]:.1f} | {r[6]:.1f} | {r[7]:.1f} | {r[8]:.1f} |")


if __name__ == "__main__":
    main()

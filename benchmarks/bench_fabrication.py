"""Parts: the rationalization's speed and figures, the joint typing and the exports.  Prints Markdown.

    .venv/bin/python benchmarks/bench_fabrication.py [--quick]

Each case runs in a fresh interpreter (its peak RSS is the process's): the preset is grown first
(not timed), then ``core.fabrication.standard_lengths.rationalize`` (best of 3; the reference
surface, P-fine grown, is made once before), the joint types at 1, 2 and 5 degrees, and
``export.write_parts`` into a temporary folder (best of 3); wall seconds with the process's CPU
seconds beside them (on a shared machine the wall time is the CPU time stretched by the load).  ``--quick`` leaves out P-fine.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
QUICK = "--quick" in sys.argv

CASE = r'''
import json, resource, sys, tempfile, time
from pathlib import Path
from tpms_grower.core.product.fabrication import FabricationSettings, make_kit
from tpms_grower.core.product.reference import fine_reference
from tpms_grower.core.product.fabrication.export import write_parts
from tpms_grower.core.product.fabrication.joints import JOINT_TOLERANCES_DEG, joint_types, module_stars
from tpms_grower.core.product.fabrication.standard_lengths import rationalize, solved_part
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation

preset, k, coverage, starts, repeat = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
sim = Simulation(load_preset(preset)[1])
sim.run()
settings = FabricationSettings(classes=None if coverage else k, coverage=coverage or None, starts=starts)
reference = fine_reference(sim)
kit = make_kit(sim, settings, reference)
weights = kit.rationalized.weights
best = cpu = float("inf")
for _ in range(repeat):
    t, c = time.perf_counter(), time.process_time()
    if coverage:
        make_kit(sim, settings, reference)
    else:
        rationalize(kit.geometry, sim.state, weights, k, settings.tolerance, 0.0, sim.half_turn_unfold(), reference,
                    starts=starts, seed=sim.settings.seed)
    best, cpu = min(best, time.perf_counter() - t), min(cpu, time.process_time() - c)
t = time.perf_counter()
stars = module_stars(sim.cell, kit.state.positions, kit.state.springs, kit.state.on_faces, kit.state.on_segments)
owner = solved_part(kit.state, sim.half_turn_unfold(), sim.size).owner
for tol in JOINT_TOLERANCES_DEG:
    joint_types(stars, kit.struts.mesh.source, kit.group.matrices, tol, owner)
joints_s = time.perf_counter() - t
export = export_cpu = float("inf")
for _ in range(repeat):
    with tempfile.TemporaryDirectory() as d:
        t, c = time.perf_counter(), time.process_time()
        write_parts(kit, Path(d), "benchmark")
        export, export_cpu = min(export, time.perf_counter() - t), min(export_cpu, time.process_time() - c)
f = kit.figures()
print(json.dumps(dict(preset=preset, springs=sim.state.spring_count, struts=f["struts"], joints=f["joints"],
                      classes=f["classes"], within1=f["share_within_1pct"], within3=f["share_within_3pct"],
                      before=f["share_before_within_tolerance"], worst=f["worst_deviation"],
                      distance=f["surface_distance_max_a"], area=f["area_change"], types=f["joint_types"],
                      seconds=best, cpu=cpu, joints_s=joints_s, export=export, export_cpu=export_cpu,
                      rss=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
'''


def run(preset, k=6, coverage=0.0, starts=1, repeat=3) -> dict:
    out = subprocess.run([sys.executable, "-c", CASE, preset, str(k), str(coverage), str(starts), str(repeat)],
                         capture_output=True, text=True, cwd=ROOT, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    cases = [("default P, K = 6", run("P")), ("default P, coverage 0.95 at +-1 %", run("P", coverage=0.95, repeat=1)),
             ("P-build, K = 6, 40 starts", run("P-build", starts=40))]
    if not QUICK:
        cases.append(("P-fine, K = 6", run("P-fine", repeat=1)))
    print(f"Machine: {platform.machine()}, {platform.system()}, Python {platform.python_version()}\n")
    print("| case | patch springs | module struts / joints | K | within +-1 % (before) | within +-3 % | worst | "
          "max distance from the surface / a | area change | rationalize s (CPU) | joint types 1/2/5 deg (s) | "
          "exports s (CPU) | peak RSS MB |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, r in cases:
        t = r["types"]
        print(f"| {name} | {r['springs']:,} | {r['struts']:,} / {r['joints']:,} | {r['classes']} | "
              f"{100 * r['within1']:.1f} % ({100 * r['before']:.1f} %) | {100 * r['within3']:.1f} % | "
              f"{100 * r['worst']:.0f} % | {r['distance']:.1e} | {r['area']:+.1e} | {r['seconds']:.2f} ({r['cpu']:.2f}) | "
              f"{t['1']} / {t['2']} / {t['5']} ({r['joints_s']:.1f}) | {r['export']:.2f} ({r['export_cpu']:.2f}) | "
              f"{r['rss']:.0f} |")


if __name__ == "__main__":
    main()

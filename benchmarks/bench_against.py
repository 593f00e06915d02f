"""In-process growth time of this checkout against another one, side by side (for a refactoring).

    python benchmarks/bench_against.py OTHER_CHECKOUT [--repeats N] [PRESET ...]

OTHER_CHECKOUT is another clone or worktree of this repository (e.g. ``git worktree add ../base
<commit>``).  Each repeat grows each preset once in a fresh process per checkout, the two
alternating, and times ``Simulation.run()`` alone (CPU time of the process, so another load on the
machine counts less than in wall time).  Prints per preset the median and best of both and the ratio
of the medians.  Default presets: P, P-fine, P-fast, D, BATWING; default repeats: 5.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the import paths of the layered core, and of the flat core/ before it
GROW = """
import sys, time
try:
    from tpms_grower.core.model.settings import load_preset
    from tpms_grower.core.product.simulation import Simulation
except ImportError:
    from tpms_grower.core.settings import load_preset
    from tpms_grower.core.simulation import Simulation
sim = Simulation(load_preset(sys.argv[1])[1])
wall, cpu = time.perf_counter(), time.process_time()
sim.run()
print(time.process_time() - cpu, time.perf_counter() - wall, sim.state.particle_count)
"""


def importable(checkout: Path, folder: Path) -> dict:
    """The environment that imports ``tpms_grower`` from ``checkout`` (a link in ``folder``)."""
    (folder / "tpms_grower").symlink_to(checkout.resolve(), target_is_directory=True)
    return dict(os.environ, PYTHONPATH=str(folder), PYTHONDONTWRITEBYTECODE="")


def grow_once(env: dict, preset: str) -> tuple[float, float, int]:
    out = subprocess.run([sys.executable, "-c", GROW, preset], env=env, capture_output=True, text=True,
                         check=True, cwd=tempfile.gettempdir())
    cpu, wall, particles = out.stdout.split()
    return float(cpu), float(wall), int(particles)


def main(argv: list[str]) -> int:
    if not argv or argv[0].startswith("-"):
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    other = Path(argv[0])
    repeats = int(argv[argv.index("--repeats") + 1]) if "--repeats" in argv else 5
    presets = [a for i, a in enumerate(argv[1:], 1) if not a.startswith("-") and argv[i - 1] != "--repeats"]
    presets = presets or ["P", "P-fine", "P-fast", "D", "BATWING"]
    with tempfile.TemporaryDirectory() as tmp:
        envs = {}
        for name, checkout in (("this", ROOT), ("other", other)):
            (Path(tmp) / name).mkdir()
            envs[name] = importable(checkout, Path(tmp) / name)
        for env in envs.values():  # bytecode compiled once, outside the timings
            grow_once(env, "P-thesis-draft")
        print(f"in-process Simulation.run(), CPU seconds, {repeats} alternating repeats; other = {other}")
        print(f"{'preset':10} {'particles':>9} {'this median':>12} {'this best':>10} {'other median':>13} "
              f"{'other best':>11} {'ratio':>6}")
        for preset in presets:
            times = {"this": [], "other": []}
            counts = {}
            for _ in range(repeats):
                for name, env in envs.items():
                    cpu, _, particles = grow_once(env, preset)
                    times[name].append(cpu)
                    counts[name] = particles
            this, that = statistics.median(times["this"]), statistics.median(times["other"])
            same = "" if counts["this"] == counts["other"] else f"  (other: {counts['other']} particles)"
            print(f"{preset:10} {counts['this']:>9} {this:>12.3f} {min(times['this']):>10.3f} {that:>13.3f} "
                  f"{min(times['other']):>11.3f} {this / that:>6.3f}{same}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Neovius, the batwing, Schwarz CLP, I-WP and F-RD against Surface Evolver, in one run.

    .venv/bin/python benchmarks/bench_cells.py [CELL ...] [--in-process]      (cells: NEOVIUS BATWING CLP IWP FRD; default: NEOVIUS BATWING)

For each preset of the cell (default, fast where it has one, and fine): our converged area error, and the first Evolver level
whose error is at most ours.  Times: our ``seconds`` (Simulation.run, best of 3, the CLI's figure)
against Evolver's own clock at that level (the best of 3 runs); whole-process wall times (a fresh interpreter growing the
patch only, and the full CLI writing every output) against a whole Evolver process that stops at that
level (its command file cut after that level's report).  Evolver's models: ``neo96.fe`` with
``run_neo.cmd`` (shared/docs/evolver, from its 7-vertex start), ``batwing96.fe`` (shared/docs/batwing, a
converged 1024-facet start built from the adjoint patch) with ``evolver/run_batwing_levels.cmd`` (the
refinement and Newton steps of its ``run_batwing.cmd``, without the diagnostics), ``clp_hex.fe``
(shared/docs/evolver/catalogue, the hexagon's 6-facet fan) with ``evolver/run_clp_levels.cmd`` (the steps
of its ``clp.cmd``, without the eigenprobe), ``iwp_run.fe`` and ``frd_run.fe`` (shared/docs/evolver/catalogue)
with ``evolver/run_iwp_levels.cmd`` and ``evolver/run_frd_levels.cmd`` (each datafile's own start, I-WP's
volume constraint dropped, then refinement and Newton steps per level).
"""

from __future__ import annotations

import os
import platform
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_soap import (EVOLVER_DOCS, GROW_ONLY, ROOT, compile_bytecode, evolver_process, evolver_run, grow,  # noqa: E402
                        process_wall)

IN_PROCESS = "--in-process" in sys.argv  # only the in-process columns (no whole-process runs)

MODELS = {  # cell: (folder, datafile, commands, reference area per unit cell)
    "NEOVIUS": (EVOLVER_DOCS, "neo96.fe", "run_neo.cmd", 3.5104781),
    "BATWING": (EVOLVER_DOCS.parent / "batwing", "batwing96.fe",
                str(Path(__file__).resolve().parent / "evolver" / "run_batwing_levels.cmd"), 5.0055061),
    "CLP": (EVOLVER_DOCS / "catalogue", "clp_hex.fe",
            str(Path(__file__).resolve().parent / "evolver" / "run_clp_levels.cmd"), 1.7816507),
    "IWP": (EVOLVER_DOCS / "catalogue", "iwp_run.fe",
            str(Path(__file__).resolve().parent / "evolver" / "run_iwp_levels.cmd"), 3.4641016),
    "FRD": (EVOLVER_DOCS / "catalogue", "frd_run.fe",
            str(Path(__file__).resolve().parent / "evolver" / "run_frd_levels.cmd"), 4.769965),
}


def evolver_to_level(docs: Path, datafile: str, commands: str, level: int) -> float:
    """Wall time of a whole Evolver process that stops after ``report(level)`` (the better of two)."""
    return min(evolver_process(datafile, commands, level, docs, repeats=2)[0])


def evolver_best(datafile: str, commands: str, exact: float, docs: Path, repeats: int = 3):
    """Evolver's run, each level's clock the best of ``repeats`` runs (as ours is the best of 3)."""
    runs = [evolver_run(datafile, commands, exact, docs) for _ in range(repeats)]
    if runs[0] is None:
        return None
    best = runs[0]
    for level, ev in best["levels"].items():
        ev["clock"] = min(run["levels"][level]["clock"] for run in runs)
    return best


def cell_table(cell: str) -> None:
    docs, datafile, commands, exact = MODELS[cell]
    evolver = evolver_best(datafile, commands, exact, docs)
    print(f"### {cell} against Surface Evolver ({datafile}, {commands})\n")
    if evolver is None:
        print("Surface Evolver (evolver-nox-d) is not installed: skipped.\n")
        return
    print("| Evolver level | facets (its model) | its error | clock s |\n|---|---|---|---|")
    for level, ev in sorted(evolver["levels"].items()):
        print(f"| {level} | {ev['facets']} | {ev['error']:+.3e} | {ev['clock']:.3f} |")
    print()
    print("| preset | particles | our error | our seconds, wall / CPU | first Evolver level at or below it | its error | "
          "Evolver clock s | ratio, wall / CPU | our process, grow only s | our CLI process s | "
          "Evolver process to that level s | ratio (processes: CLI / Evolver) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    from tpms_grower.core.model.settings import builtin_presets

    for preset in [p for p in (cell, f"{cell}-fast", f"{cell}-fine") if p in builtin_presets()]:
        sim, seconds, cpu = grow(preset)
        m = sim.metrics()
        reached = [lv for lv, ev in sorted(evolver["levels"].items()) if 0 < ev["error"] <= m["area_error"]]
        target = str(sim.settings.levels()[-1])
        grow_only = cli = float("nan")
        if not IN_PROCESS:
            grow_only = process_wall([sys.executable, "-c", GROW_ONLY, target, preset])
            out = Path(tempfile.mkdtemp(prefix="tpms-bench-cli-"))
            cli = process_wall([sys.executable, "-m", "tpms_grower", "grow", "--preset", preset, "--out", str(out / "o")])
            shutil.rmtree(out, ignore_errors=True)
        if not reached:
            print(f"| {preset} | {m['particles']} | {m['area_error']:+.3e} | {seconds:.3f} / {cpu:.3f} | not reached "
                  f"| | | | {grow_only:.3f} | {cli:.3f} | | |")
            continue
        level = reached[0]
        ev = evolver["levels"][level]
        ev_process = float("nan") if IN_PROCESS else evolver_to_level(docs, datafile, commands, level)
        print(f"| {preset} | {m['particles']} | {m['area_error']:+.3e} | {seconds:.3f} / {cpu:.3f} | {level} | "
              f"{ev['error']:+.3e} | {ev['clock']:.3f} | {seconds / ev['clock']:.3f} / {cpu / ev['clock']:.3f} | "
              f"{grow_only:.3f} | {cli:.3f} | {ev_process:.3f} | {cli / ev_process:.3f} |")
    print()


def main():
    print(f"## Cells against Surface Evolver ({platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()})\n")
    if not IN_PROCESS:
        compile_bytecode()
    for cell in [a for a in sys.argv[1:] if not a.startswith("--")] or ["NEOVIUS", "BATWING"]:
        cell_table(cell.upper())


if __name__ == "__main__":
    main()

"""Soap-mode speed against Surface Evolver, in one run.  Prints Markdown tables.

    .venv/bin/python benchmarks/bench_soap.py [--quick] [--reach] [--ordering] [--sizing] [--processes-only] [--presets P-fast,D-fast] [--levels 4,5,6,7]
                                                 [--repeats N] [--million L] [--fine P-fine,OTHER.json]

1. Surface Evolver's P run to level 5 (``evolver-nox-d -i -x -frun_p96_l5.cmd p96.fe`` in a copy of
   ``/work/shared/docs/evolver``; skipped with a note when it is not installed): its area errors and
   its own clock (process CPU seconds) at levels 4 and 5.
2. Whole processes, the presets P-fast and D-fast (``--presets``) at Evolver's levels 4-7
   (``run_p96b.cmd`` on ``p96.fe``, ``run_d48.cmd`` on ``d48.fe``): per level our growth to the same
   error with the preset's own settings (only the target length changed: the L/a with the fewest
   particles whose converged area error is at most Evolver's, searched by the error's h^2 law), our
   ``seconds`` (Simulation.run, best of 3) against Evolver's clock, and whole processes, each the
   median of N (default 5) fresh ones, wall and CPU (user + system, from wait4): a fresh interpreter
   growing the patch only, the full CLI writing patch.obj, module.obj, growth.csv and report.json,
   and Evolver's whole process stopped after that level.  Our modules' bytecode is compiled first
   (compile_bytecode).  ``--processes-only`` prints only this table.
3. ms per Newton iteration (with and without refactoring) and per remeshing pass at about 1k, 10k
   and 100k particles.
4. The orderings (SuperLU's MMD_AT_PLUS_A and COLAMD, ordering.py's nested dissection) on P's final
   Hessians from 1k to 57k dofs: the crossover that shape.DISSECTION_FROM encodes.
5. Error x triangles per unit cell: uniform spacing, curvature sizing (core/sizing.py) and the
   curvature-line grid (core/curvature_grid.py).  ``--sizing`` prints only this table.
6. The 100k-particle patch: convergence time and peak RSS (a fresh process).
7. ``--million L [--preset NAME]`` (only): the CLI on NAME (default P-fast) at L/a = L (about 10^6
   particles at 0.00028, ``--max-particles 1500000``) writing patch.ply and module.ply: growth seconds,
   writing seconds, peak RSS.

8. ``--fine PRESETS`` (only): the fine presets (built-in names or preset files, comma-separated; default
   P-fine) against Evolver's levels 0-6 of their cell's model (``run_p96b.cmd``, ``run_d48.cmd``, cut after
   ``report(6)``), N rounds (``--repeats``, default 5) that alternate one Evolver run with one growth of each
   preset: the best clock per level and our best CPU seconds, each preset's ratio to the clock of the Evolver
   level nearest its error (on a log scale: the "comparable error") and to the first level at or below it.

``--ordering`` prints only table 4.  ``--reach`` prints only an in-process table for P, P-fast, D and
D-fast against Evolver's levels 4-6 (run_p96b.cmd, run_d48.cmd), each of our rows the best of 5 runs.

Our times are wall and CPU seconds (the CPU time is what compares with Evolver's clock, its process CPU,
on a loaded machine).
"""

from __future__ import annotations

import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# One BLAS thread unless asked, as the CLI runs (__main__.py) and as Evolver's clock is one core's: a
# second thread only spins here.  Set before numpy loads (bench_cells.py imports this module first).
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EVOLVER_DOCS = Path("/work/shared/docs/evolver")
P_EXACT = 2.345102884
D_EXACT = 1.918892357
QUICK = "--quick" in sys.argv
REACH_ONLY = "--reach" in sys.argv  # only the in-process table against Evolver's levels 4-6 for P and D
EVOLVER_MODELS = {"P": ("p96.fe", "run_p96b.cmd", P_EXACT), "D": ("d48.fe", "run_d48.cmd", D_EXACT)}


def _option(name: str, default):
    return type(default)(sys.argv[sys.argv.index(name) + 1]) if name in sys.argv else default


REPEATS = _option("--repeats", 5)


def evolver_run(datafile="p96.fe", commands="run_p96_l5.cmd", exact=P_EXACT, docs=EVOLVER_DOCS):
    """Surface Evolver on ``datafile`` with ``commands`` (in a copy of ``docs``): per LEVEL line its facets,
    area error against ``exact`` and clock, and the whole process's wall time; None when not installed."""
    exe = shutil.which("evolver-nox-d")
    if exe is None or not (docs / datafile).is_file():
        return None
    work = Path(tempfile.mkdtemp(prefix="tpms-evolver-"))
    for f in docs.iterdir():
        if f.is_file():
            shutil.copy(f, work)
    if Path(commands).is_file():  # a command file of ours, beside the model
        shutil.copy(commands, work)
    started = time.perf_counter()
    out = subprocess.run([exe, "-i", "-x", f"-f{Path(commands).name}", datafile], cwd=work, capture_output=True,
                         text=True, timeout=600).stdout
    wall = time.perf_counter() - started
    levels = {}
    for m in re.finditer(r"LEVEL (\d+) facets (\d+) .*?cellA\w*\(a=1\)\s+([-\d.eE+]+) clock\s+([\d.]+)", out):
        levels[int(m.group(1))] = dict(facets=int(m.group(2)), error=float(m.group(3)) / exact - 1,
                                       clock=float(m.group(4)))
    shutil.rmtree(work, ignore_errors=True)
    return dict(levels=levels, wall=wall)


def settings_for(preset: str, target: float | None = None):
    """A preset's own settings, with only the target length changed (as ``grow --preset --length``)."""
    from tpms_grower.core.model.settings import load_preset

    settings = load_preset(preset)[1]
    return settings if target is None else settings.with_target(target)


def grow(preset: str, target: float | None = None, repeats: int = 3, **changes):
    """(the run, best wall seconds, best CPU seconds) of ``repeats`` runs of the preset (the target length
    and any ``changes`` of its settings applied); CPU time is what compares with Evolver's clock on a
    loaded machine."""
    from dataclasses import replace

    from tpms_grower.core.product.simulation import Simulation

    settings = replace(settings_for(preset, target), **changes)
    wall = cpu = np.inf
    sim = None
    for _ in range(repeats):
        sim = Simulation(settings)
        started, started_cpu = time.perf_counter(), time.process_time()
        sim.run()
        wall = min(wall, time.perf_counter() - started)
        cpu = min(cpu, time.process_time() - started_cpu)
    return sim, wall, cpu


GROW_ONLY = ("import sys; from tpms_grower.core.model.settings import load_preset; "
             "from tpms_grower.core.product.simulation import Simulation; "
             "s = Simulation(load_preset(sys.argv[2] if len(sys.argv) > 2 else 'P')[1].with_target(float(sys.argv[1]))); "
             "s.run(); assert s.engine.converged")


def timed_processes(args: list[str], repeats: int = REPEATS, cwd: Path = ROOT.parent) -> tuple[list, list]:
    """Wall and CPU (user + system, from wait4) seconds of ``repeats`` fresh processes."""
    walls, cpus = [], []
    for _ in range(repeats):
        with tempfile.TemporaryFile() as err:
            started = time.perf_counter()
            proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=err, cwd=cwd)
            _, status, usage = os.wait4(proc.pid, 0)
            walls.append(time.perf_counter() - started)
            cpus.append(usage.ru_utime + usage.ru_stime)
            if status:
                err.seek(0)
                raise RuntimeError(f"{args[:4]}...: {err.read().decode()[-500:]}")
    return walls, cpus


def process_wall(args: list[str], repeats: int = 3) -> float:
    return min(timed_processes(args, repeats)[0])


def evolver_process(datafile: str, commands: str, level: int, docs: Path = EVOLVER_DOCS,
                    repeats: int = REPEATS) -> tuple[list, list]:
    """Walls and CPUs of whole Evolver processes whose command file stops after ``report(level)``."""
    work = Path(tempfile.mkdtemp(prefix="tpms-evolver-cut-"))
    for f in docs.iterdir():
        if f.is_file():
            shutil.copy(f, work)
    text = (Path(commands) if Path(commands).is_file() else docs / commands).read_text()
    mark = next(m for m in (f"report({level});", f"level({level});") if m in text)
    (work / "cut.cmd").write_text(text[: text.index(mark) + len(mark)] + "\nq\n")
    try:
        return timed_processes([shutil.which("evolver-nox-d"), "-i", "-x", "-fcut.cmd", datafile], repeats, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def matched_length(preset: str, goal: float, guess: float, tries: int = 4):
    """The L/a with the fewest particles (of those tried) whose converged area error is at most
    ``goal``: from ``guess``, each next try follows the error's h^2 law (aiming 3 % under the goal)."""
    reached, target = [], guess
    for _ in range(tries):
        sim, _, _ = grow(preset, target, repeats=1)
        m = sim.metrics()
        if m["converged"] and 0 < m["area_error"] <= goal:
            reached.append((m["particles"], target))
        ratio = np.sqrt(0.97 * goal / abs(m["area_error"])) if m["area_error"] else 0.9
        target = max(0.0008, float(f"{target * min(max(ratio, 0.7), 1.3):.3g}"))
    return min(reached)[1] if reached else None




def _median(values) -> float:
    return float(np.median(values))


def reach_table(presets=("P-fast", "D-fast"), levels=(4, 5, 6, 7)):
    print(f"### Time to Surface Evolver's errors, whole processes (medians of {REPEATS} fresh processes)\n")
    print("Wall and CPU (user + system) seconds of each process; Evolver's clock is its own CPU time to that "
          "level. Ratios: ours / Evolver's.\n")
    print("| preset | Evolver level | its error | Evolver clock s | our L/a | particles | our error | our seconds "
          "(in-process), wall / CPU | ratio to clock, wall / CPU | Evolver process wall / CPU s | our grow-only process wall / CPU s | "
          "our CLI process wall / CPU s | CLI / Evolver process, wall / CPU |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    compile_bytecode()
    for preset in presets:
        cell = settings_for(preset).cell
        datafile, commands, exact = EVOLVER_MODELS[cell]
        evolver = evolver_run(datafile, commands, exact)
        base, _, _ = grow(preset, repeats=1)
        constant = base.metrics()["area_error"] / base.settings.levels()[-1] ** 2  # error ~ C L^2
        for level in levels:
            ev = evolver["levels"].get(level) if evolver else None
            if ev is None:
                print(f"| {preset} | {level} | Evolver not installed or no such level |||||||||||")
                continue
            guess = float(f"{(0.97 * ev['error'] / constant) ** 0.5:.3g}")
            target = matched_length(preset, ev["error"], guess)
            if target is None:
                print(f"| {preset} | {level} | {ev['error']:.3e} | {ev['clock']:.3f} | not reached from {guess} |||||||||")
                continue
            sim, seconds, cpu = grow(preset, target)
            m = sim.metrics()
            ev_wall, ev_cpu = evolver_process(datafile, commands, level)
            grow_wall, grow_cpu = timed_processes([sys.executable, "-c", GROW_ONLY, str(target), preset])
            out = Path(tempfile.mkdtemp(prefix="tpms-bench-cli-"))
            cli_wall, cli_cpu = timed_processes([sys.executable, "-m", "tpms_grower", "grow", "--preset", preset,
                                                 "--length", str(target), "--out", str(out / "o")])
            shutil.rmtree(out, ignore_errors=True)
            e_w, e_c, c_w, c_c = map(_median, (ev_wall, ev_cpu, cli_wall, cli_cpu))
            print(f"| {preset} | {level} | {ev['error']:.3e} | {ev['clock']:.3f} | {target:g} | {m['particles']} | "
                  f"{m['area_error']:.3e} | {seconds:.3f} / {cpu:.3f} | {seconds / ev['clock']:.2f} / {cpu / ev['clock']:.2f} | "
                  f"{e_w:.2f} / {e_c:.2f} | "
                  f"{_median(grow_wall):.2f} / {_median(grow_cpu):.2f} | {c_w:.2f} / {c_c:.2f} | "
                  f"**{c_w / e_w:.2f}** / {c_c / e_c:.2f} |", flush=True)
    print()


def compile_bytecode():
    """Our modules' bytecode, written once, as any Python writes it on the first import: where
    PYTHONDONTWRITEBYTECODE is set (this VM sets it) every fresh process would compile them again (about
    75 ms), a cost a user's installation pays once."""
    subprocess.run([sys.executable, "-m", "compileall", "-q", "-x", r"[/\\]\.venv", str(ROOT)], check=True,
                   stdout=subprocess.DEVNULL)


def million_table(target: float, preset: str = "P-fast"):
    """The whole CLI on about 10^6 particles (``grow --preset P-fast --length L --max-particles 1500000
    --format ply --outputs patch,module``), a fresh process: its report's growth and writing seconds, and
    the process's peak RSS (wait4)."""
    import json

    print(f"### About 10^6 particles ({preset}, L/a = {target:g}, the CLI writing patch.ply and module.ply, "
          "a fresh process)\n")
    out = Path(tempfile.mkdtemp(prefix="tpms-bench-million-"))
    with tempfile.TemporaryFile() as err:
        started = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "tpms_grower", "grow", "--preset", preset, "--length", str(target),
                                 "--max-particles", "1500000", "--format", "ply", "--outputs", "patch,module",
                                 "--out", str(out / "o")], stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT.parent)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - started
        err.seek(0)
        message = err.read().decode().strip().splitlines()
    if status:
        shutil.rmtree(out, ignore_errors=True)
        print(f"failed: {message[-1] if message else status}\n")
        return
    r = json.loads((out / "o" / "report.json").read_text())
    sizes = {p.name: p.stat().st_size for p in (out / "o").iterdir()}
    shutil.rmtree(out, ignore_errors=True)
    print("| particles | converged | area error | Hessian index | spacing CV | growth s | writing patch.ply + module.ply s | "
          "writing / growth | module triangles | module.ply MB | peak RSS MB | process wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    print(f"| {r['particles']} | {r['converged']} | {r['area_error']:+.3e} | {r['hessian_index']} | {r['length_cv']:.3f} | "
          f"{r['seconds']:.1f} | {r['output_seconds']:.1f} | {r['output_seconds'] / r['seconds']:.2f} | "
          f"{r['module_triangles']} | {sizes.get('module.ply', 0) / 1e6:.0f} | {usage.ru_maxrss / 1024:.0f} | {wall:.1f} |\n")


def reach_in_process_table(presets=("P", "P-fast", "D", "D-fast")):
    """In process, per preset (P and D: the uniform ones fabrication wants, and the fast ones): for each of
    Evolver's levels 4-6 the largest L/a (fewest particles) of a few around the h^2 estimate whose converged
    error is at most Evolver's, our best wall and CPU seconds against Evolver's clock (the in-process
    target: at most 0.15)."""
    from tpms_grower.core.model.cells import load_cell

    print("### In process: time to Evolver's levels 4-6 (P: p96.fe with run_p96b.cmd; D: d48.fe with run_d48.cmd)\n")
    print("| preset | Evolver level | its error | its clock s | our L/a | particles | our error | our seconds, wall / CPU "
          "| ratio, wall / CPU |")
    print("|---|---|---|---|---|---|---|---|---|")
    evolvers = {}
    for preset in presets:
        cell = settings_for(preset).cell
        datafile, commands, _ = EVOLVER_MODELS[cell]
        if cell not in evolvers:
            evolvers[cell] = evolver_run(datafile, commands, load_cell(cell).reference_area)
        evolver = evolvers[cell]
        if evolver is None:
            print(f"| {preset} | Surface Evolver is not installed: skipped |||||||||")
            continue
        base, _, _ = grow(preset, repeats=1)
        constant = base.metrics()["area_error"] / base.settings.levels()[-1] ** 2  # error ~ C L^2
        for level in (4, 5, 6):
            ev = evolver["levels"][level]
            estimate = (ev["error"] / constant) ** 0.5
            reached = []
            for factor in (1.06, 1.03, 1.0, 0.97, 0.94, 0.91, 0.88):
                sim, _, _ = grow(preset, estimate * factor, repeats=1)
                m = sim.metrics()
                if m["converged"] and 0 < m["area_error"] <= ev["error"]:
                    reached.append((m["particles"], estimate * factor))
            if not reached:
                print(f"| {preset} | {level} | {ev['error']:.3e} | {ev['clock']:.3f} | not reached near "
                      f"{estimate:.5f} |||||")
                continue
            target = min(reached)[1]
            sim, wall, cpu = grow(preset, target, repeats=5)
            m = sim.metrics()
            print(f"| {preset} | {level} | {ev['error']:.3e} | {ev['clock']:.3f} | {sim.settings.levels()[-1]:.5f} | "
                  f"{m['particles']} | {m['area_error']:.3e} | {wall:.3f} / {cpu:.3f} | {wall / ev['clock']:.2f} / "
                  f"{cpu / ev['clock']:.2f} |", flush=True)
    print()


def presets_table():
    print("### Presets\n")
    print("| preset | particles | area error | d_t error | mirror angle max deg | spacing CV | seconds | converged |")
    print("|---|---|---|---|---|---|---|---|")
    for name in ("P", "P-fine", "D", "D-fine"):
        sim, seconds, _ = grow(name)
        m = sim.metrics()
        dt = f"{m['d_t_error']:+.2e}" if "d_t_error" in m else "-"
        print(f"| {name} | {m['particles']} | {m['area_error']:+.3e} | {dt} | {m['mirror_angle_max_deg']:.3f} | "
              f"{m['length_cv']:.3f} | {seconds:.3f} | {m['converged']} |")
    print()


def per_iteration_table():
    from tpms_grower.core.soap.relax import relax_tangential
    from tpms_grower.core.soap.remesh import remesh_pass
    from tpms_grower.core.soap.shape import AreaNewton, newton_step

    print("### Cost per iteration (Schwarz P, the solved half of the patch)\n")
    print("| particles (patch) | Newton iteration, refactor ms | Newton iteration, reused factor ms | "
          "remeshing pass ms | the last level's remeshing (its spacing rounds and relaxation) ms |")
    print("|---|---|---|---|---|")
    targets = (0.0088, 0.0028) if QUICK else (0.0088, 0.0028, 0.00088)  # about 1k, 10k, 100k particles
    for target in targets:
        sim, _, _ = grow("P", target, repeats=1)
        eng, s = sim.engine, sim.settings
        X = eng.patch.positions
        newton = AreaNewton(eng.geometry, eng.patch.triangles, eng.patch.kind, eng.patch.constraint, eng.mean_edge)
        reps = 3 if len(X) > 20000 else 10
        t_ref = t_re = 0.0
        for _ in range(reps):
            started = time.perf_counter()
            area, g, d, terms = newton.gradient(X)
            newton_step(newton, X, area, g, d, newton.hessian(terms))
            t_ref += time.perf_counter() - started
            started = time.perf_counter()
            area, g, d, _ = newton.gradient(X)
            newton_step(newton, X, area, g, d, None)
            t_re += time.perf_counter() - started
        timings = []
        for last in (False, True):  # a plain pass, and the last level's (its spacing rounds and relaxation)
            started = time.perf_counter()
            for _ in range(reps):
                out = remesh_pass(eng.patch, eng.geometry, sim.level_length, s.remeshing, s.final_spacing_rounds if last else 0)
                if last:
                    relax_tangential(out, eng.geometry, s.final_relax_iterations)
            timings.append(1e3 * (time.perf_counter() - started) / reps)
        print(f"| {sim.state.particle_count} | {1e3 * t_ref / reps:.1f} | {1e3 * t_re / reps:.1f} | "
              f"{timings[0]:.1f} | {timings[1]:.1f} |")
    print()


def ordering_table():
    """The Hessian's fill-reducing orderings on P's final Hessians (the choice in shape.AreaNewton.factor):
    SuperLU's MMD_AT_PLUS_A and COLAMD, and the nested dissection of ordering.py (its own time apart)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    from tpms_grower.core.soap.ordering import nested_dissection
    from tpms_grower.core.soap.shape import DISSECTION_FROM, AreaNewton

    print(f"### The factorization's ordering by size (P's final Hessian; shape.py dissects from {DISSECTION_FROM} "
          f"dofs)\n")
    print("| L/a | dofs | MMD_AT_PLUS_A factor ms (CPU) | its L+U nonzeros | COLAMD factor ms | its L+U nonzeros | "
          "dissection: ordering ms | its factor ms | its L+U nonzeros | solutions' largest relative difference |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    targets = (0.006, 0.003) if QUICK else (0.006, 0.003, 0.0019, 0.0015, 0.0012, 0.00088)
    for target in targets:
        sim, _, _ = grow("P", target, repeats=1)
        eng = sim.engine
        p = eng.patch
        newton = AreaNewton(eng.geometry, p.triangles, p.kind, p.constraint, eng.mean_edge)
        _, g, _, terms = newton.gradient(p.positions)
        matrix = sp.csc_matrix((newton.hessian(terms), newton.indices, newton.indptr), shape=(newton.m, newton.m))
        edges = newton.dof_edges()
        best_order = np.inf
        for _ in range(3):
            started = time.process_time()
            order = nested_dissection(p.positions[newton.moving], edges)
            best_order = min(best_order, time.process_time() - started)
        cells, solutions = [], []
        for spec, m in (("MMD_AT_PLUS_A", matrix), ("COLAMD", matrix), ("NATURAL", matrix[order][:, order].tocsc())):
            best = np.inf
            for _ in range(3):
                started = time.process_time()
                lu = splu(m, permc_spec=spec, diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
                best = min(best, time.process_time() - started)
            if spec == "NATURAL":
                x = np.empty_like(g)
                x[order] = lu.solve(-g[order])
                cells.append(f"{1e3 * best_order:.1f}")
            else:
                x = lu.solve(-g)
            solutions.append(x)
            cells += [f"{1e3 * best:.1f}", f"{lu.L.nnz + lu.U.nnz:,}"]
        diff = max(np.abs(x - solutions[0]).max() for x in solutions[1:]) / np.abs(solutions[0]).max()
        print(f"| {target:g} | {newton.m:,} | {' | '.join(cells)} | {diff:.1e} |")
    print()


# Neovius sized by the curvature, as its presets were before they took curvature-line grids
SIZED_NEOVIUS = dict(curvature_grid_levels=0, sizing_exponent=0.5, sizing_ratio=4.0, sizing_gradation=1.2,
                     sizing_mirror=0.6, spacing_rounds=5, final_relax_iterations=10)


def sizing_table():
    """Error x triangles per unit cell (48 patches): uniform spacing, curvature sizing (sizing.py) and the
    curvature-line grid (curvature_grid.py: P-fast, D-fast and the NEOVIUS presets)."""
    print("### Error x triangles per unit cell: uniform spacing, curvature sizing, curvature-line grid\n")
    print("| preset | net | particles | triangles per cell | area error | error x triangles per cell | "
          "mirror angle max deg | spacing CV |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for preset in ("P", "D", "P-fine", "D-fine"):
        rows += [(preset, "uniform (the preset)", {}), (preset, "sizing 0.5", dict(sizing_exponent=0.5))]
    rows += [("P-fast", "curvature grid (the preset)", {}), ("D-fast", "curvature grid (the preset)", {})]
    rows += [("NEOVIUS", "uniform", dict(curvature_grid_levels=0)), ("NEOVIUS", "sizing 0.5, 0.6 on the mirrors",
                                                                        SIZED_NEOVIUS),
             ("NEOVIUS", "curvature grid (the preset)", {})]
    rows += [("BATWING", "uniform", dict(sizing_exponent=0.0)), ("BATWING", "the preset's sizing", {})]
    for preset, label, changes in rows:
        sim, _, _ = grow(preset, repeats=1, **changes)
        m = sim.metrics()
        cell_triangles = 48 * m["triangles"]
        print(f"| {preset} | {label} | {m['particles']} | {cell_triangles:,} | {m['area_error']:+.3e} | "
              f"{m['area_error'] * cell_triangles:.2f} | {m['mirror_angle_max_deg']:.2f} | {m['length_cv']:.3f} |",
              flush=True)
    print()


BIG = ("import resource, sys, time; from tpms_grower.core.model.settings import load_preset; "
       "from tpms_grower.core.product.simulation import Simulation; t = time.perf_counter(); "
       "s = Simulation(load_preset('P')[1].with_target(float(sys.argv[1]))); s.run(); t = time.perf_counter() - t; "
       "m = s.metrics(); print(m['particles'], t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "
       "m['converged'], m['area_error'], m['iterations'], m['length_cv'], m['half_turn_residual'])")


def big_table():
    print("### 100k particles (Schwarz P, fresh process)\n")
    print("| L/a | particles | converged | seconds | peak RSS MB | area error | iterations | spacing CV | half-turn residual |")
    print("|---|---|---|---|---|---|---|---|---|")
    out = subprocess.run([sys.executable, "-c", BIG, "0.00088"], capture_output=True, text=True, cwd=ROOT.parent,
                         timeout=900)
    if out.returncode:
        print(f"| 0.00088 | failed: {out.stderr.strip().splitlines()[-1]} |")
    else:
        n, t, rss, conv, err, it, cv, ht = out.stdout.split()
        print(f"| 0.00088 | {n} | {conv} | {float(t):.2f} | {float(rss):.0f} | {float(err):+.3e} | {it} | "
              f"{float(cv):.3f} | {float(ht):.1e} |")
    print()


def fine_table(presets: list[str], repeats: int = REPEATS, last_level: int = 6):
    """Fine presets against Evolver's levels up to ``last_level``, alternating runs (see the docstring, 8)."""
    from tpms_grower.core.model.settings import load_preset

    cells = {preset: load_preset(preset)[1].cell for preset in presets}
    folder = Path(tempfile.mkdtemp(prefix="tpms-fine-"))
    cut = {}  # cell: (datafile, its command file cut after report(last_level), exact area)
    for cell in sorted(set(cells.values())):
        datafile, commands, exact = EVOLVER_MODELS[cell]
        text = (EVOLVER_DOCS / commands).read_text()
        mark = f"report({last_level});"
        path = folder / f"fine_{commands}"
        path.write_text(text[: text.index(mark) + len(mark)] + "\nq\n")
        cut[cell] = (datafile, str(path), exact)
    clocks = {cell: {} for cell in cut}
    ours = {preset: dict(wall=np.inf, cpu=np.inf) for preset in presets}
    for _ in range(repeats):
        for cell, (datafile, commands, exact) in cut.items():
            run = evolver_run(datafile, commands, exact)
            if run is None:
                print("Surface Evolver (evolver-nox-d) is not installed: skipped.\n")
                return
            for level, ev in run["levels"].items():
                best = clocks[cell].setdefault(level, ev)
                best["clock"] = min(best["clock"], ev["clock"])
        for preset in presets:
            sim, wall, cpu = grow(preset, repeats=1)
            ours[preset].update(metrics=sim.metrics(), wall=min(ours[preset]["wall"], wall),
                                cpu=min(ours[preset]["cpu"], cpu))
    shutil.rmtree(folder, ignore_errors=True)
    print(f"### Fine presets against Surface Evolver's levels (best of {repeats} alternating rounds)\n")
    for cell, levels in clocks.items():
        print(f"{cell}: " + ", ".join(f"level {lv} {ev['error']:+.3e} in {ev['clock']:.3f} s"
                                      for lv, ev in sorted(levels.items())) + "\n")
    print("| preset | particles | our error | spacing CV | our seconds, wall / CPU | nearest Evolver level | its error "
          "| its clock s | ratio, CPU | first level at or below ours | its error | its clock s | ratio, CPU |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for preset in presets:
        m, levels = ours[preset]["metrics"], clocks[cells[preset]]
        error, cpu = m["area_error"], ours[preset]["cpu"]
        near = min((lv for lv in levels if levels[lv]["error"] > 0),
                   key=lambda lv: abs(np.log(levels[lv]["error"] / error)))
        below = [lv for lv in sorted(levels) if 0 < levels[lv]["error"] <= error]
        row = (f"| {preset} | {m['particles']} | {error:+.3e} | {m['length_cv']:.4f} | {ours[preset]['wall']:.3f} / "
               f"{cpu:.3f} | {near} | {levels[near]['error']:+.3e} | {levels[near]['clock']:.3f} | "
               f"{cpu / levels[near]['clock']:.3f} |")
        if below:
            ev = levels[below[0]]
            row += f" {below[0]} | {ev['error']:+.3e} | {ev['clock']:.3f} | {cpu / ev['clock']:.3f} |"
        else:
            row += " not reached | | | |"
        print(row)
    print()


def main():
    print(f"## Soap-mode benchmark ({platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()})\n")
    if REACH_ONLY:
        reach_in_process_table()
        return
    if "--ordering" in sys.argv:
        ordering_table()
        return
    if "--sizing" in sys.argv:
        sizing_table()
        return
    if "--fine" in sys.argv:
        fine_table(_option("--fine", "P-fine").split(","))
        return
    if "--million" in sys.argv:
        million_table(_option("--million", 0.00028), _option("--preset", "P-fast"))
        return
    levels = _option("--levels", "4,5" if QUICK else "4,5,6,7")
    reach_table(_option("--presets", "P-fast,D-fast").split(","), tuple(int(v) for v in levels.split(",")))
    if "--processes-only" in sys.argv:
        return
    presets_table()
    per_iteration_table()
    ordering_table()
    sizing_table()
    if not QUICK:
        big_table()


if __name__ == "__main__":
    main()

"""The command line: ``python -m tpms_grower grow [options]`` grows a patch and writes its files.

Bad input gets one line on stderr and exit code 2; the output folder appears only when the run
succeeded (it is written beside its final place and renamed).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_GROWTH_FAILED = 1


class InputError(Exception):
    """One line for the user; exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse would print its usage block; one line is the contract
        raise InputError(message)


def _lower(text: str) -> str:
    return text.lower()


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m tpms_grower", description="Grow triply periodic minimal surfaces.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    grow = sub.add_parser("grow", help="grow a fundamental patch and write patch.obj, module.obj, "
                                       "growth.csv and report.json")
    grow.add_argument("--preset", help="built-in preset name or path to a preset .json file")
    grow.add_argument("--cell", type=_lower, help="cell, e.g. p")
    grow.add_argument("--mode", type=_lower, help="model, e.g. thesis")
    grow.add_argument("--quality", type=_lower, help="draft, default or fine")
    grow.add_argument("--size", type=float, help="cube edge a, in scene units")
    grow.add_argument("--length", type=float, help="target ideal spring length, as a fraction of a")
    grow.add_argument("--k", type=float, help="tension factor k (stretched springs pull k times harder)")
    grow.add_argument("--seed", type=int, help="random seed")
    grow.add_argument("--out", type=Path, help="output folder (default ./tpms_out/<preset>/)")
    return parser


def resolve_settings(args):
    from .core.settings import DEFAULT_MODE, DEFAULT_PRESET, load_preset, preset_for

    if args.preset and (args.cell or args.mode or args.quality):
        raise InputError("--preset cannot be combined with --cell, --mode or --quality")
    if args.preset:
        name, settings = load_preset(args.preset)
    elif args.cell or args.mode or args.quality:
        name, settings = load_preset(preset_for(args.cell or "p", args.mode or DEFAULT_MODE, args.quality or "default"))
    else:
        name, settings = load_preset(DEFAULT_PRESET)
    overrides = {k: v for k, v in (("size", args.size), ("k", args.k), ("seed", args.seed)) if v is not None}
    settings = replace(settings, **overrides)
    if args.length is not None:
        if not args.length > 0:  # also catches NaN, before it reaches the schedule
            raise InputError(f"--length must be a positive number, got {args.length!r}")
        settings = settings.with_target(args.length)
    return name, settings.validated()


def _prepare_output(out: Path) -> Path:
    """A fresh temporary folder beside ``out``, proving the place is writable before the run."""
    if out.exists() and not out.is_dir():
        raise InputError(f"output path {out} exists and is not a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    except OSError as exc:
        raise InputError(f"cannot write to {out.parent}: {exc.strerror or exc}") from None


def _publish(tmp: Path, out: Path) -> None:
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{time.time_ns()}")
        out.rename(old)
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def grow(args) -> int:
    from .core.errors import SettingsError

    try:
        name, settings = resolve_settings(args)
    except SettingsError as exc:
        raise InputError(str(exc)) from None
    out = args.out if args.out is not None else Path("tpms_out") / name
    tmp = _prepare_output(out)
    try:
        run_growth(name, settings, tmp)
        _publish(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(f"wrote {out}/", file=sys.stderr)
    return 0


def run_growth(preset_name: str, settings, folder: Path) -> dict:
    """Grow, reflect and write every output file into ``folder``; report.json is written last."""
    from .core import io
    from .core.metrics import mesh_topology
    from .core.simulation import HISTORY_COLUMNS, Simulation
    from .core.symmetry import reflect

    sim = Simulation(settings)
    levels = len(sim.lengths)

    def progress(s):
        r = s.level_rows()[-1]
        print(f"level {s.level}/{levels}  L = {r['ideal_length']:.6g}  particles {r['particles']}  "
              f"springs {r['springs']}  iteration {r['iteration']}", file=sys.stderr)

    started = time.perf_counter()
    sim.run(progress=progress)
    seconds = time.perf_counter() - started

    st = sim.state
    module = reflect(sim.cell, st, sim.size)
    header = f"TPMS Grower, cell {sim.cell.name}, preset {preset_name}, cube edge {sim.size:g}; Z up"
    io.write_obj(folder / "patch.obj", st.positions, st.triangles, header + "\nfundamental patch")
    io.write_obj(folder / "module.obj", module.vertices, module.faces, header + "\nwelded module")
    io.write_csv(folder / "growth.csv", HISTORY_COLUMNS, sim.history)

    m = sim.metrics()
    topology = mesh_topology(len(module.vertices), module.faces)
    report = {"cell": sim.cell.name, "mode": settings.mode, "preset": preset_name, "size": sim.size, **m}
    report.update(
        module_triangles=len(module.faces),
        seconds=seconds,
        valence_histogram={str(k): v for k, v in m["valence_histogram"].items()},
        thesis_radius_deviation_note="max |r - R|/R of the boundary particles on the cube face, against a circle "
                                     "of radius R = a/4, as the thesis measured; the exact surface scores 0.954 % "
                                     "(its neck is not a circle)",
        reference_area_per_unit_cell=sim.cell.reference_area,
        module_euler_characteristic=topology.euler_characteristic,
        module_boundary_loops=len(topology.boundary_loops),
        module_manifold=topology.manifold,
        levels=sim.level_rows(),
        settings=settings.to_json_dict(),
    )
    io.write_json(folder / "report.json", report)
    return report


def main(argv=None) -> int:
    from .core.errors import SolverDiverged, TopologyError

    try:
        args = build_parser().parse_args(argv)
        return grow(args)
    except InputError as exc:
        print(f"tpms_grower: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (SolverDiverged, TopologyError) as exc:
        print(f"tpms_grower: the growth stopped: {exc}", file=sys.stderr)
        return EXIT_GROWTH_FAILED

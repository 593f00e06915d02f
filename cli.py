"""The command line: ``python -m tpms_grower grow [options]`` grows a patch and writes its files.

Every expected failure is one line on stderr: bad input exit 2 (before anything is written), a
growth that stops (divergence, a cap) exit 1 with its last good state written, an I/O failure exit
1, an interrupt 128 + the signal (130 for Ctrl-C).  An unexpected error prints one line and the path
of a log file holding its traceback.  The output folder is the product's alone (outputs.py).
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import asdict, replace
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_GROWTH_FAILED = 1
MESHES = ("patch", "module", "lattice")
DEFAULT_OUTPUTS = ("patch", "module")
SIZE_NOTICE = 100_000_000  # bytes: a mesh file larger than this is announced before it is written
VALUE_OPTIONS = ("--size", "--length", "--k", "--seed", "--max-particles", "--time-limit", "--standard-lengths",
                 "--coverage", "--tolerance", "--surface-tolerance", "--hubs")


class InputError(Exception):
    """One line for the user; exit code 2."""


class Interrupted(BaseException):
    """A signal asked the process to stop (a BaseException, as KeyboardInterrupt: nothing catches it
    on the way out but the clean-up)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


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
    grow.add_argument("--max-particles", type=int, help="the largest patch allowed (default 1 000 000)")
    grow.add_argument("--time-limit", type=float, help="stop the growth after this many seconds (its last good "
                                                        "state is written)")
    grow.add_argument("--out", type=Path, help="output folder (default ./tpms_out/<preset>/)")
    grow.add_argument("--format", type=_lower, default="obj", dest="mesh_format",
                      help="the meshes' file format: obj (text, default) or ply (binary, float64)")
    grow.add_argument("--outputs", default=",".join(DEFAULT_OUTPUTS),
                      help=f"which meshes to write, comma-separated from {', '.join(MESHES)} (default "
                           f"{','.join(DEFAULT_OUTPUTS)}; the lattice has --lattice N modules along each axis)")
    parts = grow.add_argument_group("parts", "rationalize the module into standard struts and write a cut list")
    parts.add_argument("--standard-lengths", type=int, metavar="K", help="K standard strut lengths")
    parts.add_argument("--coverage", type=float, metavar="C", help="the fewest standard lengths that put a share C "
                                                                   "of the struts within the tolerance")
    parts.add_argument("--tolerance", type=float, metavar="T", help="relative length tolerance (default 0.01)")
    parts.add_argument("--surface-tolerance", type=float, metavar="S",
                       help="how far a particle may leave the surface, as a fraction of a (default 0)")
    parts.add_argument("--rings", action="store_true", help="also the rings of thesis 4.3: rings.csv")
    parts.add_argument("--hubs", type=float, metavar="D", help="also a printable hub per joint type for struts of "
                                                               "diameter D (scene units): hubs/J001.stl ...")
    render = grow.add_argument_group("presentation render (headless Blender: the bpy module)")
    render.add_argument("--render", type=Path, metavar="FILE.png", help="also render a presentation picture")
    render.add_argument("--engine", type=_lower, default="cycles", choices=("cycles", "eevee", "workbench"),
                        help="render engine (default cycles)")
    render.add_argument("--resolution", default="800x600", help="picture size WxH in pixels (default 800x600)")
    render.add_argument("--samples", type=int, default=12, help="samples per pixel (default 12)")
    render.add_argument("--display", type=_lower, default="module", choices=("patch", "module", "lattice"),
                        help="what the picture shows (default module)")
    render.add_argument("--lattice", type=int, default=2, help="modules along each axis of the lattice (1-10), for "
                                                               "the picture and --outputs lattice")
    render.add_argument("--thickness", type=float, default=0.0,
                        help="show the surface as a shell this thick, in scene units (default 0: bare)")
    render.add_argument("--struts", action="store_true", help="show the springs as tubes")
    render.add_argument("--picture", type=_lower, default="studio", choices=("studio", "blueprint", "transparent"),
                        help="the picture's preset: view, background, colours, shadows (default studio)")
    render.add_argument("--view", type=_lower, choices=("three-quarter", "front", "top", "axonometric"),
                        help="where the camera looks from (default: the picture's)")
    return parser


def _joined_values(argv: list[str]) -> list[str]:
    """``--size -inf`` as ``--size=-inf``: argparse takes a value starting with '-' that is not a plain
    negative number for an option."""
    out = []
    for arg in argv:
        if out and out[-1] in VALUE_OPTIONS and arg.startswith("-") and arg[1:2].isalpha():
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def render_options(args, size: float) -> dict | None:
    """The checked render options (None without --render); InputError for any that cannot be used."""
    if args.render is None:
        return None
    from .headless import bpy_problem

    path = args.render.resolve()
    if path.suffix.lower() != ".png":
        raise InputError(f"--render {args.render}: the picture is a PNG, its name must end in .png")
    if not path.parent.is_dir():
        raise InputError(f"--render {args.render}: the folder {path.parent} does not exist")
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        raise InputError(f"--resolution {args.resolution}: expected WxH, e.g. 800x600") from None
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise InputError(f"--resolution {args.resolution}: each side must be 16 to 8192 pixels")
    if not 1 <= args.samples <= 4096:
        raise InputError(f"--samples {args.samples}: must be 1 to 4096")
    if not 1 <= args.lattice <= 10:
        raise InputError(f"--lattice {args.lattice}: must be 1 to 10")
    if not (0.0 <= args.thickness < size):  # NaN fails too
        raise InputError(f"--thickness {args.thickness}: must be at least 0 and less than the cell size {size:g}")
    problem = bpy_problem()  # before the growth: a render that cannot start fails now, not after it
    if problem:
        raise InputError(f"--render needs Blender as a Python module (bpy): {problem}; ./tpms test sets it up")
    return {"path": path, "engine": args.engine, "resolution": (width, height), "samples": args.samples,
            "display": args.display, "counts": (args.lattice,) * 3, "thickness": args.thickness,
            "struts": args.struts, "picture": args.picture, "view": args.view}


def output_options(args, settings, fabrication) -> tuple[str, tuple[str, ...]]:
    """The checked mesh format and the meshes to write; InputError for any that cannot be used."""
    from .core.model.estimate import lattice_particles
    from .core.product.io import MESH_FORMATS, PLY_MAX_VERTICES

    if args.mesh_format not in MESH_FORMATS:
        raise InputError(f"--format {args.mesh_format}: unknown format; available: {', '.join(MESH_FORMATS)}")
    names = [name.strip().lower() for name in args.outputs.split(",")]
    unknown = [name for name in names if name not in MESHES]
    if unknown:
        raise InputError(f"--outputs {args.outputs}: unknown output {unknown[0]!r}; available: {', '.join(MESHES)}")
    if not 1 <= args.lattice <= 10:
        raise InputError(f"--lattice {args.lattice}: must be 1 to 10")
    outputs = tuple(name for name in MESHES if name in names)
    largest = lattice_particles(settings, (args.lattice,) * 3 if "lattice" in outputs else (1, 1, 1))
    if args.mesh_format == "ply" and largest > PLY_MAX_VERTICES:
        raise InputError(f"about {largest:,} vertices estimated in the largest mesh, more than a PLY's "
                         f"{PLY_MAX_VERTICES:,} (int32 indices): fewer modules or a longer target length")
    if fabrication is not None and (args.mesh_format != "obj" or outputs != DEFAULT_OUTPUTS):
        raise InputError("--format and --outputs choose the grown surface's meshes; with --standard-lengths or "
                         "--coverage the files are the kit's (patch.obj, module.obj)")
    return args.mesh_format, outputs


def resolve_settings(args):
    from .core.model.settings import DEFAULT_MODE, DEFAULT_PRESET, load_preset, preset_for, shadowed_data_files

    for line in shadowed_data_files():
        print(f"tpms_grower: {line}", file=sys.stderr)
    for option in ("preset", "cell", "mode", "quality"):
        value = getattr(args, option)
        if value is not None and not value.strip():
            raise InputError(f"--{option} must not be empty")
    chosen = [args.cell, args.mode, args.quality]
    if args.preset is not None and any(v is not None for v in chosen):
        raise InputError("--preset cannot be combined with --cell, --mode or --quality")
    if args.preset is not None:
        name, settings = load_preset(args.preset)
    elif any(v is not None for v in chosen):
        name, settings = load_preset(preset_for(args.cell or "p", args.mode or DEFAULT_MODE, args.quality or "default"))
    else:
        name, settings = load_preset(DEFAULT_PRESET)
    overrides = {k: v for k, v in (("size", args.size), ("k", args.k), ("seed", args.seed),
                                   ("max_particles", args.max_particles)) if v is not None}
    settings = replace(settings, **overrides)
    if args.length is not None:
        if not args.length > 0:  # also catches NaN, before it reaches the schedule
            raise InputError(f"--length must be a positive number, got {args.length!r}")
        settings = settings.with_target(args.length)
    return name, settings.validated()


KIT_FILES_PER_MODULE_OBJ = 8  # a kit's files (cut list, joints, module, patch) against its module.obj: 7 on P-thesis-draft


def check_budget(settings, fabrication, mesh_format: str, meshes: tuple[str, ...], lattice, render, out: Path) -> None:
    """Before the growth: the files' bytes, estimated from the particles the settings give, against the
    free disk where --out goes, and a render's memory against the memory available; InputError when
    either does not fit (a lattice of ten modules a side can need terabytes)."""
    from .core.model.estimate import RENDER_BYTES_PER_FACE, available_memory, patch_particles, lattice_particles
    from .core.product.io import mesh_bytes

    def size(level, counts):  # (vertices, triangles) of the patch, the module or the lattice
        vertices = patch_particles(settings) if level == "patch" else lattice_particles(settings, counts)
        return vertices, 2 * vertices  # a disk of V particles has about 2V triangles

    if fabrication is not None:
        need = KIT_FILES_PER_MODULE_OBJ * mesh_bytes("obj", *size("module", (1, 1, 1)))
    else:
        need = sum(mesh_bytes(mesh_format, *size(name, (1, 1, 1) if name == "module" else lattice))
                   for name in meshes)
    folder = out
    while not folder.exists():  # the disk it will be on
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if need > free:
        raise InputError(f"the outputs need about {need / 1e9:,.1f} GB on disk, {free / 1e9:,.1f} GB are free at "
                         f"{folder}: fewer modules (--lattice), fewer outputs or a longer target length")
    if render is not None:
        faces = size(render["display"], render["counts"])[1] * (2 if render["thickness"] > 0 else 1)
        memory, have = faces * RENDER_BYTES_PER_FACE, available_memory()
        if memory > have:
            raise InputError(f"--render: about {faces:,} faces to render, about {memory / 2**30:.1f} GB, more than "
                             f"the {have / 2**30:.1f} GB of memory available: a smaller --lattice or --display module")


def resolve_fabrication(args, settings):
    """The parts settings asked for on the command line or by the preset (``standard_lengths``), or None."""
    if args.standard_lengths is None and args.coverage is None and settings.standard_lengths:
        args.standard_lengths = settings.standard_lengths
    if args.standard_lengths is None and args.coverage is None:
        given = [flag for flag, value in (("--tolerance", args.tolerance), ("--surface-tolerance", args.surface_tolerance),
                                          ("--rings", args.rings or None), ("--hubs", args.hubs))
                 if value is not None]
        if given:
            raise InputError(f"{given[0]} needs --standard-lengths K or --coverage C")
        return None
    from .core.product.fabrication import DEFAULT_TOLERANCE, FabricationSettings  # only now: 0.07 s of imports

    if args.hubs is not None and not 0 < args.hubs <= settings.size:
        raise InputError(f"--hubs must be a strut diameter in (0, a = {settings.size:g}], got {args.hubs!r}")
    return FabricationSettings(
        classes=args.standard_lengths, coverage=args.coverage,
        tolerance=DEFAULT_TOLERANCE if args.tolerance is None else args.tolerance,
        surface_tolerance=0.0 if args.surface_tolerance is None else args.surface_tolerance,
        starts=settings.fabrication_starts).validated()


def grow(args) -> int:
    from . import outputs
    from .core.model.deadline import Deadline
    from .core.model.errors import CellError, SettingsError
    from .core.product.folders import FolderError, publish

    # --time-limit covers the whole command (checked below); the phases after the growth are said as they start
    deadline = Deadline(args.time_limit, announce=lambda doing: print(f"parts: {doing}", file=sys.stderr))
    try:
        name, settings = resolve_settings(args)
        fabrication = resolve_fabrication(args, settings)
        mesh_format, meshes = output_options(args, settings, fabrication)
        render = render_options(args, settings.size)
        if args.time_limit is not None and not 0 < args.time_limit <= 1e6:  # also NaN
            raise InputError(f"--time-limit must be a number of seconds in (0, 1e6], got {args.time_limit!r}")
        out = outputs.target_folder(args.out if args.out is not None else outputs.default_folder(name))
        check_budget(settings, fabrication, mesh_format, meshes, (args.lattice,) * 3, render, out)
        partial = outputs.partial_folder(out)  # the first thing made: every argument is checked
    except (SettingsError, CellError, FolderError) as exc:
        raise InputError(str(exc)) from None
    try:
        report, sim = run_growth(name, settings, partial.output, deadline, fabrication, args.rings, args.hubs,
                                 mesh_format, meshes, (args.lattice,) * 3)
        publish(partial, out)
    except (FolderError, SettingsError, CellError) as exc:  # a coverage no K reaches, a seed no disk
        raise InputError(str(exc)) from None
    finally:
        partial.remove()
    if report["stopped"]:
        print(f"tpms_grower: stopped: {report['stopped']}; written to {out}/ (converged: {str(report['converged']).lower()})",
              file=sys.stderr)
        return EXIT_GROWTH_FAILED
    print(f"wrote {out}/", file=sys.stderr)
    if render is not None:
        from .headless import render_grown

        try:
            written = render_grown(sim, **render)
        except SettingsError as exc:
            print(f"tpms_grower: the render failed: {exc}", file=sys.stderr)
            return EXIT_GROWTH_FAILED
        except (KeyboardInterrupt, Interrupted) as exc:  # the render is stopped; the outputs stay written
            signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
            return _fail(f"interrupted ({signal.Signals(signum).name}) while rendering: {out}/ is written, "
                         f"no picture", 128 + signum)
        print(f"wrote {written}", file=sys.stderr)
    return 0


def run_growth(preset_name: str, settings, folder: Path, deadline=None, fabrication=None,
               rings: bool = False, hub_diameter: float | None = None, mesh_format: str = "obj",
               meshes: tuple[str, ...] = DEFAULT_OUTPUTS, lattice=(2, 2, 2)) -> tuple[dict, object]:
    """Grow, reflect and write every output file into ``folder``; report.json is written last.
    ``meshes`` (of MESHES) are written as ``mesh_format`` files, the module and the lattice copy by
    copy (symmetry.WeldedBlocks: never the whole mesh in memory); their topology figures come from
    the patch and the seam map (symmetry.welded_topology).  With ``fabrication``
    (core.fabrication.FabricationSettings) the patch and the module are written as rationalized,
    with the parts' files beside them.  ``deadline`` (core.model.deadline) stops the growth, and any
    phase of the parts, once passed: parts not made, the grown surface is written.  Returns the report
    and the Simulation (for a render)."""
    from .core.model.deadline import UNLIMITED
    from .core.product import io
    from .core.product.folders import listing, manifest_record
    from .core.product.simulation import HISTORY_COLUMNS, Simulation
    from .core.model.errors import LimitExceeded, SolverDiverged, TopologyError
    from .core.product.symmetry import welded_topology

    deadline = deadline or UNLIMITED
    sim = Simulation(settings)
    levels = len(sim.lengths)

    def progress(s):
        r = s.level_rows()[-1]
        print(f"level {s.level}/{levels}  L = {r['ideal_length']:.6g}  particles {r['particles']}  "
              f"springs {r['springs']}  iteration {r['iteration']}", file=sys.stderr)

    started = time.perf_counter()
    stopped = None
    try:
        sim.run(progress=progress, deadline=deadline)
    except (SolverDiverged, LimitExceeded, TopologyError) as exc:  # the simulation kept its last good state
        stopped = str(exc)
    seconds = time.perf_counter() - started

    st = sim.state
    header = f"TPMS Grower, cell {sim.cell.name}, preset {preset_name}, cube edge {sim.size:g}; Z up"
    kit, unmade = None, None
    extra = {}
    if fabrication is not None:
        from .core.product.fabrication import make_kit
        from .core.product.fabrication.export import write_parts
        from .core.product.fabrication.rings import make_rings
        from .core.product.reference import fine_reference

        try:
            kit = make_kit(sim, fabrication, fine_reference(sim, deadline), deadline)
            ring_set = None
            if rings:
                deadline.phase("making the rings")
                ring_set = make_rings(kit)
            deadline.phase("writing the parts")
            started_export = time.perf_counter()
            write_parts(kit, folder, header, ring_set, hub_diameter, deadline)
            kit.seconds["export"] = time.perf_counter() - started_export
        except LimitExceeded as exc:  # the grown surface is written as without parts
            kit, unmade = None, f"{exc}: no parts made"
            for entry in folder.iterdir():  # the kit's files written so far (the folder is this run's own)
                if entry.is_dir():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
    if kit is not None:
        io.write_obj(folder / "patch.obj", kit.state.positions, st.triangles, header + "\nfundamental patch, rationalized")
        topology = kit.topology
        module_figures = (topology.euler_characteristic, len(topology.boundary_loops), topology.manifold,
                          len(kit.struts.mesh.faces))
    else:
        started_output = time.perf_counter()
        if "patch" in meshes:
            _write_mesh(folder / f"patch.{mesh_format}", mesh_format, st.positions, st.triangles,
                        header + "\nfundamental patch")
        for name, counts in (("module", (1, 1, 1)), ("lattice", tuple(lattice))):
            if name in meshes:
                _write_welded(folder / f"{name}.{mesh_format}", mesh_format, sim, st, counts,
                              header + ("\nwelded module" if name == "module" else
                                        f"\nwelded lattice of {'x'.join(map(str, counts))} modules"))
        extra["output_seconds"] = time.perf_counter() - started_output
        topology = welded_topology(sim.cell, st)
        module_figures = (topology.euler_characteristic, topology.boundary_loops, topology.manifold, topology.faces)
        if "lattice" in meshes:
            lattice_topology = welded_topology(sim.cell, st, tuple(lattice))
            extra.update(lattice_counts=list(lattice), lattice_euler_characteristic=lattice_topology.euler_characteristic,
                         lattice_boundary_loops=lattice_topology.boundary_loops,
                         lattice_manifold=lattice_topology.manifold, lattice_triangles=lattice_topology.faces)
    io.write_csv(folder / "growth.csv", HISTORY_COLUMNS, sim.history)

    m = sim.metrics()
    report = {"cell": sim.cell.name, "mode": settings.mode, "preset": preset_name, "size": sim.size, **m}
    if stopped:
        report["converged"] = False
    report.update(
        **manifest_record(listing(folder) + ["report.json"]),  # what makes the folder the product's (folders.py)
        stopped=stopped or unmade,
        module_triangles=module_figures[3],
        seconds=seconds,
        valence_histogram={str(k): v for k, v in m["valence_histogram"].items()},
        thesis_radius_deviation_note="max |r - R|/R of the boundary particles on the cube face, against a circle "
                                     "of radius R = a/4, as the thesis measured; the exact surface scores 0.954 % "
                                     "(its neck is not a circle)",
        reference_area_per_unit_cell=sim.cell.reference_area,
        module_euler_characteristic=module_figures[0],
        module_boundary_loops=module_figures[1],
        module_manifold=module_figures[2],
        **extra,
        levels=sim.level_rows(),
        settings=settings.to_json_dict(),
    )
    if kit is not None:
        from .core.product.fabrication.export import SIZE_UNITS

        report["fabrication"] = {**kit.figures(), "length_unit": SIZE_UNITS, "settings": asdict(kit.settings)}
        if rings:
            report["fabrication"]["rings"] = ring_set.figures
    io.write_json(folder / "report.json", report)
    return report, sim


def _write_mesh(path: Path, fmt: str, vertices, faces, comment: str, table=None, counts=None) -> None:
    """One mesh file; above SIZE_NOTICE bytes its size is said first (exact for a PLY, estimated for an OBJ)."""
    from .core.product.io import mesh_bytes, write_mesh

    n, f = counts if counts is not None else (len(vertices), len(faces))
    size = mesh_bytes(fmt, n, f, comment)
    if size > SIZE_NOTICE:
        print(f"writing {path.name}: {'about ' if fmt == 'obj' else ''}{size / 1e6:,.0f} MB", file=sys.stderr)
    write_mesh(path, fmt, vertices, faces, comment, table, counts)


def _write_welded(path: Path, fmt: str, sim, state, counts, comment: str) -> None:
    """The welded module or lattice, streamed copy by copy."""
    from .core.product.symmetry import WeldedBlocks

    blocks = WeldedBlocks(sim.cell, state, sim.size, counts)
    table, vertices = blocks.coordinate_blocks()
    _write_mesh(path, fmt, vertices, blocks.face_blocks(), comment, table, (blocks.vertex_count, blocks.face_count))


def main(argv=None) -> int:
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _raise_interrupted)
    if hasattr(signal, "SIGXFSZ"):  # a file-size limit: a write fails with EFBIG instead of killing us
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        args = build_parser().parse_args(_joined_values(list(sys.argv[1:] if argv is None else argv)))
        return grow(args)
    except InputError as exc:
        return _fail(f"error: {exc}", EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        return _fail("interrupted (SIGINT): nothing written", 128 + signal.SIGINT)
    except Interrupted as exc:
        return _fail(f"interrupted ({exc}): nothing written", 128 + exc.signum)
    except OSError as exc:
        return _fail(f"cannot write the output: {exc.strerror or exc}"
                     f"{f' ({exc.filename})' if exc.filename else ''}: nothing written", EXIT_GROWTH_FAILED)
    except Exception as exc:  # a defect: one line, the traceback in a log file
        with tempfile.NamedTemporaryFile("w", prefix="tpms_grower-error-", suffix=".log", delete=False) as log:
            traceback.print_exc(file=log)
        return _fail(f"internal error ({type(exc).__name__}: {str(exc)[:200]}); the traceback is in {log.name}",
                     EXIT_GROWTH_FAILED)


def _raise_interrupted(signum, _frame):
    raise Interrupted(signum)


def _fail(message: str, code: int) -> int:
    from .core.model.files import printable  # a file's name in the message may hold escape sequences

    print(f"tpms_grower: {printable(message)}", file=sys.stderr)
    return code

"""The presentation render from the command line: Blender as a Python module (``bpy``), headless.

``grow … --render FILE.png`` grows as usual, then renders in a process of its own: it enables this
folder as an extension in a temporary Blender user folder and repository (nothing of the user's
Blender settings is read or written), makes a surface holding the grown state and runs
``tpms.render_presentation`` on it.  Blender renders in C and sees no Python signal until it is done,
so the render runs in a child the command kills at once when it is interrupted; the child dies with
the command (Linux: PR_SET_PDEATHSIG).  The state, the Blender folders and the child's answer live in
one work folder (a ``folders.Staging`` in the temporary folder), locked while its command runs: the
command removes it, and a later render sweeps one whose command was killed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = "tpms_cli"
MODULE = f"bl_ext.{REPO}.tpms_grower"


BPY_IMPORT_SECONDS = 120  # bpy's import takes about 1.5 s


def bpy_problem() -> str:
    """Why Blender as a Python module cannot render here ("" when it can): no ``bpy``, or one that fails
    to import -- tried in a process of its own (with a temporary user folder), so that the growth
    before the render runs without Blender loaded."""
    if importlib.util.find_spec("bpy") is None:
        return "there is no bpy module in this environment"
    with tempfile.TemporaryDirectory(prefix="tpms-blender-user-") as user:
        try:
            tried = subprocess.run([sys.executable, "-c", "import bpy"], capture_output=True, text=True,
                                   env=dict(os.environ, BLENDER_USER_RESOURCES=user), timeout=BPY_IMPORT_SECONDS)
        except subprocess.TimeoutExpired:
            return f"importing bpy took more than {BPY_IMPORT_SECONDS} s"
    if tried.returncode != 0:
        lines = [line.strip() for line in tried.stderr.splitlines() if line.strip()]
        return f"importing bpy failed: {lines[-1][:200] if lines else f'exit status {tried.returncode}'}"
    return ""


RENDER_TARGET = "tpms-render"  # the name its work folders are staged for, in the temporary folder


def render_grown(sim, path: Path, engine: str, resolution: tuple[int, int], samples: int, display: str,
                 counts: tuple[int, int, int], thickness: float, struts: bool, picture: str,
                 view: str | None) -> Path:
    """Render the grown simulation's presentation picture to ``path`` in a child process; raises
    SettingsError (one line).  An interruption (KeyboardInterrupt, or the command's own signal
    exception) kills the child and removes the work folder before it goes on."""
    import numpy as np

    from .core.model.errors import SettingsError
    from .core.model.settings import PRESET_SCHEMA_VERSION
    from .core.product.folders import Staging, sweep

    temporary = Path(tempfile.gettempdir())
    sweep(temporary)  # the work folders of renders whose command was killed
    staged = Staging(temporary / RENDER_TARGET, "answer.json")  # locked until removed
    work = staged.output
    try:
        np.savez(work / "state.npz", **sim.snapshot())
        (work / "job.json").write_text(json.dumps({
            "settings": dict(sim.settings.to_json_dict(), schema_version=PRESET_SCHEMA_VERSION),
            "path": str(path), "engine": engine,
            "resolution": list(resolution), "samples": samples, "display": display, "counts": list(counts),
            "thickness": thickness, "struts": struts, "picture": picture, "view": view}))
        # the child imports this package as this process did: by its name, from the folder above it
        above = str(Path(__file__).parent.parent)
        (work / "tmp").mkdir()  # Blender's own temporary folder too: a killed child leaves it here
        env = dict(os.environ, TMPDIR=str(work / "tmp"), PYTHONPATH=os.pathsep.join(
            [above] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
        with open(work / "stderr.txt", "wb") as errors:
            child = subprocess.Popen([sys.executable, "-m", f"{__package__}.headless", str(work)], env=env,
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=errors,
                                     preexec_fn=_die_with_parent if os.name == "posix" else None)
            try:
                code = child.wait()
            finally:
                if child.poll() is None:  # interrupted: the render stops now, not when Blender is done
                    child.kill()
                    child.wait()
        answer = work / "answer.json"
        if not answer.is_file():  # it crashed: its last words, if any
            reason = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit {code}"
            said = (work / "stderr.txt").read_bytes()[-2000:].decode(errors="replace").strip().splitlines()
            raise SettingsError(f"Blender stopped while rendering ({reason}){': ' + said[-1] if said else ''}")
        answer = json.loads(answer.read_text())
        if "error" in answer:
            raise SettingsError(answer["error"])
        return Path(answer["written"])
    finally:
        staged.remove()


def _die_with_parent() -> None:
    """In the child, before it runs: the kernel kills it when the command dies (even by SIGKILL)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: an interrupted command still kills it itself
        pass


def _render_job(work: Path) -> None:
    """The child: render the job in ``work`` and write its answer there."""
    import numpy as np

    from .core.model.errors import SettingsError
    from .core.model.settings import settings_from_dict
    from .core.product.simulation import Simulation

    job = json.loads((work / "job.json").read_text())
    settings = settings_from_dict(job["settings"], "the render's job")
    with np.load(work / "state.npz") as arrays:
        sim = Simulation.from_snapshot(settings, {k: arrays[k] for k in arrays.files})
    try:
        written = _render_here(sim, Path(job["path"]), job["engine"], tuple(job["resolution"]), job["samples"],
                               job["display"], tuple(job["counts"]), job["thickness"], job["struts"],
                               job["picture"], job["view"], work)
        answer = {"written": str(written)}
    except SettingsError as exc:
        answer = {"error": str(exc)}
    (work / "answer.json").write_text(json.dumps(answer))


def _render_here(sim, path: Path, engine: str, resolution: tuple[int, int], samples: int, display: str,
                 counts: tuple[int, int, int], thickness: float, struts: bool, picture: str, view: str | None,
                 work: Path) -> Path:
    """Render in this process (the child), with Blender's folders inside ``work``."""
    user = work / "blender-user"
    user.mkdir()
    os.environ["BLENDER_USER_RESOURCES"] = str(user)  # before bpy is imported: never the user's own settings
    import bpy  # noqa: I001
    import addon_utils

    folder = work / "blender-repo"
    folder.mkdir()
    (folder / "tpms_grower").symlink_to(Path(__file__).resolve().parent, target_is_directory=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    prefs = bpy.context.preferences
    prefs.extensions.repos.new(name=REPO, module=REPO, custom_directory=str(folder), source='USER')
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # what enabling says (data files left out) was said already
            addon_utils.enable(MODULE, default_set=True, handle_error=None)
        ext = sys.modules[MODULE]
        registry = sys.modules[MODULE + ".operators.registry"]
        props_settings = sys.modules[MODULE + ".operators.props_settings"]
        stored_state = sys.modules[MODULE + ".operators.stored_state"]
        presentation = sys.modules[MODULE + ".operators.presentation"]
        stack = sys.modules[MODULE + ".operators.stack"]
        errors = sys.modules[MODULE + ".core.model.errors"]
        assert ext is not None
        bpy.ops.tpms.add_surface(cell=sim.settings.cell, mode=sim.settings.mode.upper())
        obj = bpy.context.active_object
        props = obj.tpms
        props_settings.apply_settings(props, sim.settings)
        props.size = sim.size  # the grown size (apply_settings keeps the scene's)
        props_settings.remember_exact(props, {"size": sim.size})
        props.display = display.upper()
        props.lattice_x, props.lattice_y, props.lattice_z = counts
        props.use_solidify, props.thickness = thickness > 0, thickness
        # the grown state becomes the surface's (as if grown in Blender)
        engine_sim = ext.core.product.simulation.Simulation.from_snapshot(
            props_settings.settings_from_props(props), sim.snapshot())
        registry.remember(registry.ensure_uid(obj), engine_sim)
        registry.write(obj, engine_sim, force_topology=True)
        stored_state.store_state(obj, engine_sim)
        stack.update_stack(obj, len(engine_sim.state.triangles))
        try:
            chosen = presentation.PICTURES[picture.upper()]
            if view is not None:
                chosen = dataclasses.replace(chosen, view=view.upper().replace("-", "_"))
            written = presentation.render_presentation(bpy.context, obj, str(path), engine.upper(), resolution,
                                                       samples, struts, chosen)
        except errors.SettingsError as exc:
            from .core.model.errors import SettingsError

            raise SettingsError(str(exc)) from None
        return Path(written)
    finally:
        # the repository entry stays (removing one crashes bpy 4.2 at exit); it lives in the temporary
        # user folder, removed with the work folder
        addon_utils.disable(MODULE, default_set=True, handle_error=None)


if __name__ == "__main__":
    _render_job(Path(sys.argv[1]))

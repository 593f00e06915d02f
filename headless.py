"""The presentation render from the command line: Blender as a Python module (``bpy``), headless.

``grow … --render FILE.png`` grows as usual, then enables this folder as an extension in a
temporary Blender user folder and repository (nothing of the user's Blender settings is read or
written), makes a surface holding the grown state and runs ``tpms.render_presentation`` on it.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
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


def render_grown(sim, path: Path, engine: str, resolution: tuple[int, int], samples: int, display: str,
                 counts: tuple[int, int, int], thickness: float, struts: bool) -> Path:
    """Render the grown simulation's presentation picture to ``path``; raises SettingsError (one line)."""
    user = tempfile.mkdtemp(prefix="tpms-blender-user-")
    os.environ["BLENDER_USER_RESOURCES"] = user  # before bpy is imported: never the user's own settings
    import bpy  # noqa: I001
    import addon_utils

    folder = Path(tempfile.mkdtemp(prefix="tpms-blender-repo-"))
    (folder / "tpms_grower").symlink_to(Path(__file__).resolve().parent, target_is_directory=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    prefs = bpy.context.preferences
    prefs.extensions.repos.new(name=REPO, module=REPO, custom_directory=str(folder), source='USER')
    try:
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
            written = presentation.render_presentation(bpy.context, obj, str(path), engine.upper(), resolution,
                                                       samples, struts)
        except errors.SettingsError as exc:
            from .core.model.errors import SettingsError

            raise SettingsError(str(exc)) from None
        return Path(written)
    finally:
        addon_utils.disable(MODULE, default_set=True, handle_error=None)
        # the repository entry stays (removing one crashes bpy 4.2 at exit); it lives in the temporary
        # user folder, removed with it
        shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(user, ignore_errors=True)

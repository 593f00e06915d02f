"""The Linux zip installed as a user would: into a Blender whose Python has no scipy of its own.

The Blender is a second virtual environment with only the running one's ``bpy`` and numpy (made once,
beside it, as ``bpy-only/``); each step runs in its own process of it, with a temporary
``BLENDER_USER_RESOURCES``: install the zip from disk and enable it, add a surface, grow, bake, save;
reopen in a new process and grow on; uninstall.
"""

import importlib.metadata
import json
import os
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = f"python{sys.version_info.major}.{sys.version_info.minor}"
MODULE = "bl_ext.user_default.tpms_grower"

INSTALL_AND_GROW = """
import json, sys
import bpy, numpy
zip_path, blend = sys.argv[1:]
assert bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True) \\
    == {'FINISHED'}
import scipy, scipy.sparse.linalg, scipy.spatial
assert bpy.ops.tpms.add_surface(cell='P', mode='SOAP') == {'FINISHED'}
obj = bpy.context.active_object
assert bpy.ops.tpms.grow(steps=3) == {'FINISHED'}
sim = sys.modules["%s.operators.registry"].cached(obj)
before = set(bpy.data.objects)
assert bpy.ops.tpms.bake(what='MODULE') == {'FINISHED'}
(baked,) = set(bpy.data.objects) - before
bpy.ops.wm.save_as_mainfile(filepath=blend)
print("RESULT", json.dumps({"enabled": "%s" in bpy.context.preferences.addons, "scipy": scipy.__file__,
                            "numpy": numpy.__file__, "iteration": sim.iteration,
                            "particles": sim.state.particle_count, "vertices": len(obj.data.vertices),
                            "triangles": len(obj.data.polygons), "baked": len(baked.data.polygons),
                            "modifiers": len(baked.modifiers)}))
""" % (MODULE, MODULE)

REOPEN_GROW_UNINSTALL = """
import json, sys
import bpy, addon_utils
# Blender's start-up enables the add-ons its saved preferences list; bpy as a module starts with the
# defaults (and 4.2.0's crashes in wm.read_userpref), so the installed extension is enabled by name.
addon_utils.enable("%s", default_set=True, handle_error=None)
bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
enabled = "%s" in bpy.context.preferences.addons
where = sys.modules["%s"].__file__
obj = bpy.data.objects["TPMS P"]
bpy.context.view_layer.objects.active = obj
registry = sys.modules["%s.operators.registry"]
assert bpy.ops.tpms.grow(steps=2) == {'FINISHED'}
iteration = registry.cached(obj).iteration
import scipy
scipy_file = scipy.__file__
repos = bpy.context.preferences.extensions.repos
index = next(i for i, r in enumerate(repos) if r.module == "user_default")
assert bpy.ops.extensions.package_uninstall(repo_index=index, pkg_id="tpms_grower") == {'FINISHED'}
print("RESULT", json.dumps({"enabled": enabled, "where": where, "iteration": iteration,
                            "vertices": len(obj.data.vertices), "scipy": scipy_file,
                            "after": "%s" in bpy.context.preferences.addons}))
""" % ((MODULE,) * 5)


@pytest.fixture(scope="session")
def bpy_only():
    """The python of an environment with this one's bpy and numpy and nothing else (made on first use)."""
    bpy_version, numpy_version = importlib.metadata.version("bpy"), np.__version__
    env = Path(sys.prefix) / "bpy-only"
    stamp = env / f".tpms-bpy-{bpy_version}-numpy-{numpy_version}"
    if not stamp.exists():
        subprocess.run([sys.executable, "-m", "venv", "--clear", str(env)], check=True)
        subprocess.run([env / "bin" / "python", "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                        f"bpy=={bpy_version}", f"numpy=={numpy_version}"], check=True)
        stamp.touch()
    python = env / "bin" / "python"
    probe = subprocess.run([python, "-c", "import scipy"], capture_output=True, text=True)
    assert probe.returncode != 0 and "No module named 'scipy'" in probe.stderr  # no scipy of its own
    return python


@pytest.fixture(scope="session")
def linux_zip(tmp_path_factory):
    """The Linux zip as tools/build_extension.py builds it (the wheels cached in wheels/)."""
    out = tmp_path_factory.mktemp("dist")
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "build_extension.py"), "--platform", "linux-x64",
                             "--output-dir", str(out), "--staging-dir", str(tmp_path_factory.mktemp("stage"))],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    (zip_path,) = out.glob("tpms_grower-*-linux_x64.zip")
    return zip_path


MINIMAL_EXTENSION = {
    "blender_manifest.toml": 'schema_version = "1.0.0"\nid = "minimal"\nversion = "1.0.0"\nname = "Minimal"\n'
                             'tagline = "One property with an update callback"\nmaintainer = "TPMS Grower tests"\n'
                             'type = "add-on"\nblender_version_min = "4.2.0"\nlicense = ["SPDX:GPL-3.0-or-later"]\n'
                             'wheels = ["./wheels/minimalwheel-1.0-py3-none-any.whl"]\n',
    "__init__.py": "import bpy\n\n\nclass MinimalSettings(bpy.types.PropertyGroup):\n"
                   "    size: bpy.props.FloatProperty(update=lambda self, context: None)\n\n\n"
                   "def register():\n    bpy.utils.register_class(MinimalSettings)\n\n\n"
                   "def unregister():\n    bpy.utils.unregister_class(MinimalSettings)\n",
}
MINIMAL_WHEEL = {
    "minimalwheel/__init__.py": "",
    "minimalwheel-1.0.dist-info/METADATA": "Metadata-Version: 2.1\nName: minimalwheel\nVersion: 1.0\n",
    "minimalwheel-1.0.dist-info/WHEEL": "Wheel-Version: 1.0\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
    "minimalwheel-1.0.dist-info/top_level.txt": "minimalwheel\n",
    "minimalwheel-1.0.dist-info/RECORD": "",
}
INSTALL_AND_UNINSTALL = """
import sys, bpy
assert bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo="user_default", enable_on_install=True) \\
    == {'FINISHED'}
import minimalwheel
index = next(i for i, r in enumerate(bpy.context.preferences.extensions.repos) if r.module == "user_default")
assert bpy.ops.extensions.package_uninstall(repo_index=index, pkg_id="minimal") == {'FINISHED'}
print("RESULT {}")
"""


def in_blender(python, user: Path, script: str, *args) -> tuple[int, dict]:
    """Run ``script`` in a new process of that Blender: its exit code and what it printed after RESULT."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(HOME=str(user), BLENDER_USER_RESOURCES=str(user))
    result = subprocess.run([python, "-c", script, *map(str, args)], capture_output=True, text=True, cwd=user, env=env)
    lines = [line for line in result.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, result.stdout[-3000:] + result.stderr[-3000:]
    return result.returncode, json.loads(lines[-1].removeprefix("RESULT "))


@pytest.fixture(scope="session")
def blender_own_uninstall(bpy_only, tmp_path_factory):
    """What this Blender does on uninstalling a minimal extension (one property with an update callback,
    one pure-Python wheel): (exit code, paths left in its user folder).  bpy 4.2.0 segfaults at exit (in
    bpy_class_free) and leaves the unpacked wheel; 5.0.1 and 5.3.1 exit 0 and leave nothing."""
    from test_build_extension import tool

    folder = tmp_path_factory.mktemp("minimal")
    source = folder / "minimal"
    (source / "wheels").mkdir(parents=True)
    for name, text in MINIMAL_EXTENSION.items():
        (source / name).write_text(text)
    with zipfile.ZipFile(source / "wheels" / "minimalwheel-1.0-py3-none-any.whl", "w") as z:
        for name, text in MINIMAL_WHEEL.items():
            z.writestr(name, text)
    subprocess.run([sys.executable, str(tool.blender_ext()), "build", "--source-dir", str(source), "--output-dir",
                    str(folder)], check=True, capture_output=True)
    user = folder / "user"
    user.mkdir()
    code, _ = in_blender(bpy_only, user, INSTALL_AND_UNINSTALL, folder / "minimal-1.0.0.zip")
    return code, left_behind(user, "minimal")


def left_behind(user: Path, *names) -> list[str]:
    """The paths under the user folder named after the extension or its wheels."""
    return sorted(str(p.relative_to(user)) for p in user.rglob("*") if any(n in p.name for n in names))


def test_the_linux_zip_installs_grows_reopens_and_uninstalls_in_a_blender_without_scipy(bpy_only, linux_zip,
                                                                                        tmp_path, request):
    user = tmp_path / "blender-user"
    user.mkdir()
    blend = tmp_path / "grown.blend"
    code, first = in_blender(bpy_only, user, INSTALL_AND_GROW, linux_zip, blend)
    assert code == 0
    site = user / "extensions" / ".local" / "lib" / PY / "site-packages"
    assert first["enabled"]
    assert Path(first["scipy"]).is_relative_to(site)  # the zip's own wheel, unpacked for this Python
    assert Path(first["numpy"]).is_relative_to(bpy_only.parents[1])  # Blender's numpy, not bundled
    assert first["iteration"] == 3 and first["vertices"] == first["particles"] >= 3  # the mesh is the state
    assert first["triangles"] > 0 and first["baked"] == 48 * first["triangles"] and first["modifiers"] == 0

    code, second = in_blender(bpy_only, user, REOPEN_GROW_UNINSTALL, blend)
    assert second["enabled"] and Path(second["scipy"]).is_relative_to(site)
    assert Path(second["where"]).is_relative_to(user / "extensions" / "user_default" / "tpms_grower")
    assert second["iteration"] == 5  # resumed where the saved file stopped, grown on by 2
    assert second["vertices"] >= 3
    assert not second["after"]
    assert not (user / "extensions" / "user_default" / "tpms_grower").exists()
    left = left_behind(user, "tpms", "scipy")
    if code == 0 and left == []:
        return
    # Every step was done and reported.  What remains may only be what Blender itself does for any
    # extension: crash at exit, leave the unpacked wheels (never anything of the extension's own).
    own_code, own_left = request.getfixturevalue("blender_own_uninstall")
    assert code == 0 or code == own_code == -signal.SIGSEGV
    own_leaves_its_wheel = any(p.startswith(f"extensions/.local/lib/{PY}/site-packages/minimalwheel") for p in own_left)
    assert left == [] or (own_leaves_its_wheel and all(Path(user, p).is_relative_to(site) and "scipy" in p
                                                       for p in left))

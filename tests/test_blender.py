"""The extension in the real bpy module (Blender as a Python module), headless."""

import bpy  # noqa: I001 -- bpy first: it puts Blender's own modules (addon_utils) on the path
import addon_utils
import pytest

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULE = "bl_ext.tpms_test.tpms_grower"


@pytest.fixture
def extension_repo(tmp_path):
    # Blender finds an extension as <repo folder>/<id>; a symlink named after the id is enough.
    (tmp_path / "tpms_grower").symlink_to(ROOT, target_is_directory=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    repo = bpy.context.preferences.extensions.repos.new(
        name="tpms_test", module="tpms_test", custom_directory=str(tmp_path), source='USER')
    yield repo
    bpy.context.preferences.extensions.repos.remove(repo)


def test_extension_enables_and_disables_in_blender(extension_repo):
    for _ in range(3):
        addon_utils.enable(MODULE, default_set=True, handle_error=None)
        assert MODULE in bpy.context.preferences.addons
        addon_utils.disable(MODULE, default_set=True, handle_error=None)
        assert MODULE not in bpy.context.preferences.addons

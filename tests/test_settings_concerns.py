"""Settings by concern: every setting in one concern, each mode's list complete, the remesher given
only its own settings."""

import inspect
import re
from dataclasses import fields
from pathlib import Path

from tpms_grower.core.model.settings import CONCERNS, MODE_FIELDS, Remeshing, Settings, load_preset
from tpms_grower.core.soap import remesh

ROOT = Path(__file__).resolve().parents[1]
WHAT_THE_SURFACE_IS = {"cell", "mode", "size", "description"}


def test_every_setting_belongs_to_exactly_one_concern():
    listed = [name for names in CONCERNS.values() for name in names]
    assert len(listed) == len(set(listed))
    assert set(listed) == {f.name for f in fields(Settings)} - WHAT_THE_SURFACE_IS


def settings_read_by(folder: str) -> set[str]:
    """The Settings fields the engine's modules read (``settings.x``, ``s.x``, ``sim.settings.x``)."""
    names = {f.name for f in fields(Settings)}
    read = set()
    for path in (ROOT / "core" / folder).glob("*.py"):
        read |= set(re.findall(r"\b(?:settings|s)\.([a-z_]+)", path.read_text())) & names
    return read


def test_each_mode_lists_every_solver_setting_its_engine_reads():
    for mode, folder in (("soap", "soap"), ("thesis", "thesis")):
        read = settings_read_by(folder)
        assert read, folder  # the scan sees the engine's reads
        missing = read - set(MODE_FIELDS[mode]) - set(CONCERNS["schedule"]) - WHAT_THE_SURFACE_IS
        assert missing == set(), (mode, missing)


def test_the_remesher_takes_only_its_own_settings():
    for name, function in inspect.getmembers(remesh, inspect.isfunction):
        if function.__module__ == remesh.__name__:
            assert "settings" not in inspect.signature(function).parameters, name
    code = re.sub(r'""".*?"""', "", (ROOT / "core/soap/remesh.py").read_text(), flags=re.S)
    assert re.findall(r"(?<!\.)\bsettings\b", code) == []  # no Settings object reaches it
    preset = load_preset("P-fine")[1]
    remeshing = preset.remeshing
    assert isinstance(remeshing, Remeshing)
    assert {f.name: getattr(remeshing, f.name) for f in fields(Remeshing)} == {
        f.name: getattr(preset, f.name) for f in fields(Remeshing)}
    own = set(CONCERNS["spacing"] + CONCERNS["remeshing"] + CONCERNS["sizing"])
    assert {f.name for f in fields(Remeshing)} <= own

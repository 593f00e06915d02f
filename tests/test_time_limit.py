"""--time-limit covers the whole command: the growth, the reference surface the parts are held on,
the parts themselves; each phase after the growth is said as it starts, and one that would pass the
limit is not made (the grown surface is written, the report says why)."""

import json
import time

import pytest

from tpms_grower.core.model.deadline import Deadline
from tpms_grower.core.model.errors import LimitExceeded
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.fabrication import FabricationSettings, make_kit
from tpms_grower.core.product.reference import net_reference
from tpms_grower.core.product.simulation import Simulation


def test_the_parts_stop_at_the_command_s_time_limit_and_the_grown_surface_is_written(tmp_path, monkeypatch, capsys):
    """P-thesis-draft grows in about a second; its parts are held on P-fine, grown first (made slow
    here: it starts only once the limit has passed), then rationalized."""
    from tpms_grower import cli
    from tpms_grower.core.product import reference

    limit = 3.0
    real_run = Simulation.run

    def slow_reference_run(sim, *args, **kwargs):
        if sim.settings.description == load_preset("P-fine")[1].description:
            time.sleep(limit)
        return real_run(sim, *args, **kwargs)

    monkeypatch.setattr(Simulation, "run", slow_reference_run)
    monkeypatch.setattr(reference, "_FINE_NETS", {})
    started = time.perf_counter()
    code = cli.main(["grow", "--preset", "P-thesis-draft", "--standard-lengths", "2", "--time-limit", str(limit),
                     "--out", str(tmp_path / "o")])
    wall = time.perf_counter() - started
    assert wall < limit + 3, wall  # the growth, the sleep and the files: no reference growth, no parts
    lines = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("level ")]
    assert code == 1
    assert lines == ["parts: growing the reference surface P-fine",
                     f"tpms_grower: stopped: the time limit of {limit:g} s passed while growing the reference surface "
                     f"P-fine: no parts made; written to {tmp_path / 'o'}/ (converged: true)"], lines
    report = json.loads((tmp_path / "o/report.json").read_text())
    assert report["converged"] is True and "no parts made" in report["stopped"] and "fabrication" not in report
    assert sorted(report["files"]) == ["growth.csv", "module.obj", "patch.obj", "report.json"]
    assert reference._FINE_NETS == {}  # an unfinished reference is not kept for the next kit


@pytest.mark.parametrize("phase", ["rationalizing the strut lengths", "typing the joints"])
def test_each_phase_of_the_parts_stops_at_the_deadline(monkeypatch, phase):
    sim = Simulation(load_preset("P-thesis-draft")[1])
    sim.run()
    deadline = Deadline(60.0)
    if phase == "typing the joints":  # the limit passes while the struts are made
        from tpms_grower.core.product import fabrication

        made, calls = fabrication.module_struts, []

        def struts_then_late(*args):  # the second call: the rationalized module's struts
            calls.append(1)
            if len(calls) == 2:
                deadline.end = time.perf_counter() - 1
            return made(*args)

        monkeypatch.setattr(fabrication, "module_struts", struts_then_late)
    else:
        deadline.end = time.perf_counter() - 1
    with pytest.raises(LimitExceeded, match=f"the time limit of 60 s passed while {phase}"):
        make_kit(sim, FabricationSettings(classes=2), net_reference(sim.state), deadline)


def test_a_kit_half_written_when_the_limit_passes_is_dropped_for_the_grown_surface(tmp_path, monkeypatch, capsys):
    from tpms_grower import cli
    from tpms_grower.core.product import reference
    from tpms_grower.core.product.fabrication import export

    limit = 3.0
    monkeypatch.setattr(reference, "fine_reference", lambda sim, deadline: net_reference(sim.state))
    real_joints = export.write_joints

    def slow_joints(*args):  # the limit passes while the joints are written
        time.sleep(limit)
        return real_joints(*args)

    monkeypatch.setattr(export, "write_joints", slow_joints)
    code = cli.main(["grow", "--preset", "P-thesis-draft", "--standard-lengths", "2", "--time-limit", str(limit),
                     "--out", str(tmp_path / "o")])
    lines = [line for line in capsys.readouterr().err.splitlines() if not line.startswith(("level ", "parts: "))]
    assert code == 1 and lines == [
        f"tpms_grower: stopped: the time limit of {limit:g} s passed while writing the parts (cutlist.svg): no parts "
        f"made; written to {tmp_path / 'o'}/ (converged: true)"], lines
    report = json.loads((tmp_path / "o/report.json").read_text())
    assert sorted(report["files"]) == ["growth.csv", "module.obj", "patch.obj", "report.json"]
    assert "rationalized" not in (tmp_path / "o/module.obj").read_text().splitlines()[1]

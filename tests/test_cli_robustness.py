"""The command line under hostile input: nothing lost, nothing hangs, one clear line."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tpms_grower.core.model.errors import LimitExceeded
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
THESIS = json.loads((ROOT / "presets/P-thesis-draft.json").read_text())


def run_cli(*args, cwd=None, **kw):
    return subprocess.run([sys.executable, "-m", "tpms_grower", "grow", *args], capture_output=True, text=True,
                          cwd=cwd, **kw)


def one_line(result, code, text):
    """Exit ``code`` and, besides the progress lines of a growth that ran, one line saying ``text``."""
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("level ")]
    assert result.returncode == code, result.stderr
    assert len(lines) == 1 and text in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def preset_file(path: Path, **changes) -> Path:
    data = dict(THESIS)
    data.update(changes)
    path.write_text(json.dumps(data))
    return path


def hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".tpms"))


# --- 1, 2: the output folder is the product's alone ----------------------------------------------------
def test_an_out_folder_with_other_files_is_refused_before_the_growth(tmp_path):
    out = tmp_path / "mine"
    (out / "sub").mkdir(parents=True)
    (out / "notes.txt").write_text("keep me")
    (out / "sub" / "data.bin").write_bytes(b"\0" * 10)
    started = time.perf_counter()
    one_line(run_cli("--preset", "P-thesis-draft", "--out", str(out)), 2, "holds files this program did not write")
    assert time.perf_counter() - started < 10  # refused before growing
    assert (out / "notes.txt").read_text() == "keep me" and (out / "sub" / "data.bin").exists()
    assert hidden(tmp_path) == []


def test_out_dot_and_other_non_names_are_refused(tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    for out in (".", "", "/", "..", "x" * 300):
        one_line(run_cli("--preset", "P-thesis-draft", "--out", out, cwd=tmp_path), 2, "--out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_a_preset_named_dot_dot_json_cannot_delete_earlier_results(tmp_path):
    assert run_cli("--preset", "P-thesis-draft", cwd=tmp_path).returncode == 0
    earlier = (tmp_path / "tpms_out" / "P-thesis-draft" / "report.json").read_text()
    for name in ("..json", "...json"):
        preset = preset_file(tmp_path / name)
        one_line(run_cli("--preset", str(preset), cwd=tmp_path), 2, "--out")
    assert (tmp_path / "tpms_out" / "P-thesis-draft" / "report.json").read_text() == earlier


def test_a_previous_output_is_replaced_and_the_folder_is_not_private(tmp_path):
    out = tmp_path / "o"
    for seed in ("1", "2"):
        assert run_cli("--preset", "P-thesis-draft", "--seed", seed, "--out", str(out)).returncode == 0
    report = json.loads((out / "report.json").read_text())
    assert report["settings"]["seed"] == 2 and report["written_by"] == "tpms_grower"
    assert sorted(report["files"]) == sorted(p.name for p in out.iterdir())
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask
    assert hidden(tmp_path) == []


def test_a_symlinked_out_stays_a_link_and_a_dangling_one_is_refused(tmp_path):
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    for _ in range(2):
        assert run_cli("--preset", "P-thesis-draft", "--out", str(link)).returncode == 0
    assert link.is_symlink() and (target / "report.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"]
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    one_line(run_cli("--preset", "P-thesis-draft", "--out", str(dangling)), 2, "symbolic link to nothing")
    assert not (tmp_path / "nowhere").exists()


def test_concurrent_runs_into_one_folder_both_succeed(tmp_path):
    out = tmp_path / "o"
    runs = [subprocess.Popen([sys.executable, "-m", "tpms_grower", "grow", "--preset", "P-thesis-draft", "--seed",
                              str(seed), "--out", str(out)], stderr=subprocess.PIPE, text=True) for seed in (1, 2, 3)]
    for run in runs:
        _, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
    assert json.loads((out / "report.json").read_text())["settings"]["seed"] in (1, 2, 3)
    assert hidden(tmp_path) == []


# --- 6, 9: signals, killed runs and failing writes ---------------------------------------------------------
SLOW = ("--preset", "P", "--length", "0.0009")  # about 100 000 particles: seconds, long enough to be interrupted


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_gives_one_line_and_leaves_nothing(tmp_path, signum, code):
    run = subprocess.Popen([sys.executable, "-m", "tpms_grower", "grow", *SLOW, "--out", str(tmp_path / "o")],
                           stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not hidden(tmp_path) and time.time() < deadline:  # the growth has started
        time.sleep(0.05)
    time.sleep(0.3)
    assert run.poll() is None, "the run ended before the signal"
    run.send_signal(signum)
    _, err = run.communicate(timeout=60)
    assert run.returncode == code, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("tpms_grower: interrupted") and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_the_folder_of_a_killed_run_is_removed_by_the_next_run(tmp_path):
    run = subprocess.Popen([sys.executable, "-m", "tpms_grower", "grow", *SLOW, "--out", str(tmp_path / "o")],
                           stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not hidden(tmp_path) and time.time() < deadline:
        time.sleep(0.05)
    run.kill()
    run.wait()
    assert hidden(tmp_path), "the killed run left its partial folder"
    assert run_cli("--preset", "P-thesis-draft", "--out", str(tmp_path / "o")).returncode == 0
    assert hidden(tmp_path) == [] and (tmp_path / "o" / "report.json").exists()


def test_a_failing_write_is_one_line_and_leaves_nothing(tmp_path):
    script = "import resource; resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))"
    result = subprocess.run(
        [sys.executable, "-c", f"{script}; import sys; from tpms_grower.cli import main; "
                               f"sys.exit(main(['grow', '--preset', 'P-thesis-draft', '--out', {str(tmp_path / 'o')!r}]))"],
        capture_output=True, text=True)
    one_line(result, 1, "cannot write the output")
    assert list(tmp_path.iterdir()) == []


# --- 5, 6, 8: bad values are one line, before any work ------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (("--size", "1e308"), "size must be a number in [1e-06, 1e+06], got 1e+308"),
    (("--size", "1e-308"), "size must be a number in [1e-06, 1e+06], got 1e-308"),
    (("--size", "-inf"), "size must be a number in [1e-06, 1e+06], got -inf"),
    (("--preset", "P-thesis", "--length", "0.7"), "ideal length L/a = 0.7 is larger than 0.5"),
    (("--preset", "P-thesis", "--length", "1"), "ideal length L/a = 1 is larger than 0.5"),
    (("--cell", ""), "--cell must not be empty"),
    (("--preset", ""), "--preset must not be empty"),
    (("--preset", "P", "--max-particles", "1000"), "more than max_particles 1,000"),
])
def test_values_out_of_bounds_are_refused(tmp_path, args, message):
    one_line(run_cli(*args, "--out", str(tmp_path / "o")), 2, message)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("changes, message", [
    ({"topology_every": 5000, "level_step_cap": 3000}, "topology_every 5000 must not exceed level_step_cap 3000"),
    ({"length_levels": [], "length_start": 0.23, "length_target": 0.031, "length_rate": 0.999999},
     "length_rate must be a number in [0.001, 0.999]"),
    ({"length_levels": [], "length_start": 0.23, "length_target": 0.0021, "length_rate": 0.95},
     "the schedule has 93 levels, more than 64"),
    ({"ring_radii": [0.001]}, "more than max_particles"),
    ({"level_step_cap": 2**31}, "level_step_cap must be an integer in [1, 100000]"),
    ({"seed": 2**40}, "seed must be an integer in [0, 2.14748e+09]"),
    ({"schema_version": True}, "schema_version must be 1"),
    ({"schema_version": 1.0}, "schema_version must be 1"),
    ({"description": "x" * 3000}, "description must be text of at most 2000 characters"),
])
def test_presets_out_of_bounds_are_refused_before_any_work(tmp_path, changes, message):
    preset = preset_file(tmp_path / "p.json", **changes)
    one_line(run_cli("--preset", str(preset), "--out", str(tmp_path / "o")), 2, message)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json"]


def test_deep_huge_and_many_digit_presets_are_one_line(tmp_path):
    cases = {
        "deep1000.json": "[" * 1000 + "]" * 1000,
        "deep100000.json": "[" * 100_000 + "]" * 100_000,
        "digits.json": json.dumps(THESIS)[:-1] + ', "seed": ' + "9" * 5000 + "}",
        "huge.json": json.dumps(dict(THESIS, description="x" * 1_100_000)),
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        result = run_cli("--preset", str(tmp_path / name), "--out", str(tmp_path / "o"))
        one_line(result, 2, f"preset {name}: ")


def test_a_preset_saved_from_blender_runs_on_the_command_line(tmp_path):
    preset = preset_file(tmp_path / "saved.json", blender={"display": "MODULE", "lattice": [2, 2, 2], "weld": False})
    result = run_cli("--preset", str(preset), "--out", str(tmp_path / "o"))
    assert result.returncode == 0, result.stderr


# --- 5: caps checked at every iteration ------------------------------------------------------------
def test_the_particle_cap_is_checked_at_every_iteration_and_keeps_the_last_good_state():
    settings = load_preset("P-thesis")[1]
    from dataclasses import replace

    sim = Simulation(replace(settings, max_particles=60))  # estimated 59: accepted; it grows to 64
    with pytest.raises(LimitExceeded, match="more than max_particles 60; kept the state before it"):
        sim.run()
    assert sim.state.particle_count <= 60
    sim.state.positions.sum()  # a state, not a half-built one


def test_a_level_ends_at_its_step_cap_between_topology_passes():
    from dataclasses import replace

    settings = replace(load_preset("P-thesis")[1], topology_every=7, level_step_cap=10, length_levels=(0.23, 0.2))
    sim = Simulation(settings.validated())
    sim.step(10)
    assert sim.level == 1  # the cap (10) ended the level although 10 is no multiple of 7


# --- 10, 11: a stopped growth writes its last good state; strict JSON -------------------------------------
def test_a_diverging_growth_writes_its_last_good_state_and_says_so(tmp_path):
    preset = preset_file(tmp_path / "wild.json", dt=5.0, k=1e6)
    result = run_cli("--preset", str(preset), "--out", str(tmp_path / "o"))
    one_line(result, 1, "kept the last state that passed the disk check (iteration 0); written to")
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["converged"] is False and "diverged" in report["stopped"]
    assert (tmp_path / "o" / "module.obj").stat().st_size > 0


def test_report_json_is_strict_json(tmp_path):
    assert run_cli("--cell", "D", "--out", str(tmp_path / "d")).returncode == 0

    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    report = json.loads((tmp_path / "d" / "report.json").read_text(), parse_constant=refuse)
    assert report["thesis_radius_deviation"] is None  # D has no neck to measure


def test_a_bpy_that_fails_to_import_is_refused_before_the_growth(tmp_path):
    fake = tmp_path / "fake" / "bpy"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text('raise ImportError("this bpy is broken")\n')
    path = os.pathsep.join(p for p in (str(fake.parent), os.environ.get("PYTHONPATH", "")) if p)
    result = run_cli("--preset", "P-thesis-draft", "--render", str(tmp_path / "p.png"), "--out", str(tmp_path / "o"),
                     env=dict(os.environ, PYTHONPATH=path))
    one_line(result, 2, "--render needs Blender as a Python module (bpy): importing bpy failed: "
                        "ImportError: this bpy is broken; ./tpms test sets it up")
    assert "level " not in result.stderr and not (tmp_path / "o").exists()  # refused before the growth

"""The command line under hostile input: nothing lost, nothing hangs, one clear line."""

import json
import os
import shutil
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
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith(("level ", "parts: "))]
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


KIT = ("--preset", "P-thesis-draft", "--standard-lengths", "2", "--hubs", "5")


def tree(folder: Path) -> dict:
    """Every file under ``folder`` by its relative path, with its bytes."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_report_lists_the_files_of_sub_folders_and_a_new_kit_replaces_the_old_whole(tmp_path):
    out = tmp_path / "o"
    assert run_cli(*KIT, "--rings", "--out", str(out)).returncode == 0
    listed = json.loads((out / "report.json").read_text())["files"]
    assert sorted(listed) == sorted(tree(out)) and "hubs/J001.stl" in listed and "hubs" not in listed
    assert run_cli(*KIT[:-2], "--out", str(out)).returncode == 0  # no rings, no hubs
    listed = json.loads((out / "report.json").read_text())["files"]
    assert sorted(listed) == sorted(tree(out)) and not {"rings.csv", "ring_pairs.csv", "hubs"} & set(os.listdir(out))


@pytest.mark.parametrize("intrusion", ["hubs/my_notes.txt", "growth.csv/precious.txt", "hubs/mine/deeper.txt"])
def test_a_users_file_anywhere_in_an_earlier_output_is_refused_and_kept(tmp_path, intrusion):
    out = tmp_path / "o"
    assert run_cli(*KIT, "--out", str(out)).returncode == 0
    mine = out / intrusion
    if mine.parent.is_file():  # a listed file replaced by the user's folder
        mine.parent.unlink()
    mine.parent.mkdir(parents=True, exist_ok=True)
    mine.write_text("keep me")
    before = tree(out)
    one_line(run_cli(*KIT, "--out", str(out)), 2, "holds files this program did not write")
    assert tree(out) == before and hidden(tmp_path) == []


def test_nothing_is_created_before_every_argument_is_checked(tmp_path):
    for limit in ("-1", "0", "nan"):
        one_line(run_cli("--preset", "P-thesis-draft", "--out", "deep/a/b/o", "--time-limit", limit, cwd=tmp_path),
                 2, "--time-limit must be a number of seconds")
    assert list(tmp_path.iterdir()) == []


# a run that dies (as SIGKILL would: no clean-up) at the k-th rename of a folder beside --out, just before
# or just after it
DIE_AT_RENAME = """import os, sys
parent, k, after = os.path.realpath(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "after"
real, count = os.rename, [0]
def rename(src, dst, **kw):
    if parent in (os.path.dirname(os.path.realpath(src)), os.path.dirname(os.path.realpath(dst))):
        count[0] += 1
        if count[0] == k and not after:
            os._exit(9)
        try:
            return real(src, dst, **kw)
        finally:
            if count[0] == k:
                os._exit(9)
    return real(src, dst, **kw)
os.rename = rename
from tpms_grower.cli import main
sys.exit(main(sys.argv[4:]))
"""


@pytest.mark.parametrize("when", ["before", "after"])
def test_a_kill_at_any_rename_of_the_publish_step_loses_no_output(tmp_path, when):
    out = tmp_path / "o"
    for k in range(1, 20):
        for folder in (out, tmp_path / "other"):
            shutil.rmtree(folder, ignore_errors=True)
        assert run_cli("--preset", "P-thesis-draft", "--seed", "1", "--out", str(out)).returncode == 0
        earlier = tree(out)
        result = subprocess.run([sys.executable, "-c", DIE_AT_RENAME, str(tmp_path), str(k), when, "grow", "--preset",
                                 "P-thesis-draft", "--seed", "2", "--out", str(out)], capture_output=True, text=True)
        if result.returncode == 0:  # k is past the last rename
            assert json.loads((out / "report.json").read_text())["settings"]["seed"] == 2
            break
        assert result.returncode == 9, result.stderr
        # the earlier output is at --out, or the new one is, or the earlier one waits in a hidden folder
        kept = [tree(p) for p in [out, *tmp_path.glob(".tpms-*/*")] if p.is_dir() and (p / "report.json").exists()]
        assert earlier in kept
        # the next run (into another folder beside it) puts one of them back at --out and leaves nothing hidden
        assert run_cli("--preset", "P-thesis-draft", "--out", str(tmp_path / "other")).returncode == 0
        seed = json.loads((out / "report.json").read_text())["settings"]["seed"]
        assert seed in (1, 2) and (seed == 2 or tree(out) == earlier)
        assert hidden(tmp_path) == []
    else:
        raise AssertionError("the run never finished")
    assert k > 2  # publishing over an earlier output took more than one rename: each was a place to die


HOLD_LOCK = """import fcntl, sys
lock = open(sys.argv[1], "r+")
fcntl.flock(lock, fcntl.LOCK_EX)
print("locked", flush=True)
sys.stdin.read()
"""


def temporary_folder(parent: Path, name: str) -> Path:
    """A writer's temporary folder as a run leaves it: its lock file and an output being written."""
    folder = parent / name
    (folder / "output").mkdir(parents=True)
    (folder / "output" / "growth.csv").write_text("being written\n")
    (folder / "lock").write_text(json.dumps({"target": "o", "manifest": "report.json"}))  # where it goes back
    return folder


@pytest.mark.parametrize("name", [".tpms-partial-999999999-abc", f".tpms-partial-{os.getpid()}-abc",
                                  ".tpms-old-999999999-abc"])
def test_a_temporary_folder_is_swept_exactly_when_its_lock_is_free(tmp_path, name):
    folder = temporary_folder(tmp_path, name)
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(folder / "lock")], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "locked\n"
        # a live writer's folder, whatever its name says of a pid, is left alone (and not put in place)
        assert run_cli("--preset", "P-thesis-draft", "--out", str(tmp_path / "p")).returncode == 0
        assert (folder / "output" / "growth.csv").read_text() == "being written\n"
        assert not (tmp_path / "o").exists()
    finally:
        holder.communicate("")
    # its writer gone, the next run sweeps it (an earlier output: it goes back to the folder it came from)
    assert run_cli("--preset", "P-thesis-draft", "--out", str(tmp_path / "p")).returncode == 0
    assert hidden(tmp_path) == []
    if name.startswith(".tpms-old-"):
        assert (tmp_path / "o" / "growth.csv").read_text() == "being written\n"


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


def test_a_failing_write_leaves_the_earlier_output_whole(tmp_path):
    out = tmp_path / "o"
    assert run_cli(*KIT, "--out", str(out)).returncode == 0
    before = tree(out)
    script = "import resource; resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))"
    result = subprocess.run(
        [sys.executable, "-c", f"{script}; import sys; from tpms_grower.cli import main; "
                               f"sys.exit(main(['grow', *{list(KIT)!r}, '--seed', '2', '--out', {str(out)!r}]))"],
        capture_output=True, text=True)
    one_line(result, 1, "cannot write the output")
    assert tree(out) == before and hidden(tmp_path) == []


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
    settings = load_preset("P-thesis-draft")[1]
    from dataclasses import replace

    sim = Simulation(replace(settings, max_particles=26))  # estimated 24: accepted; it grows to 28
    with pytest.raises(LimitExceeded, match="more than max_particles 26; kept the state before it"):
        sim.run()
    assert sim.state.particle_count <= 26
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


# --- the files it reads: regular files within their bound, their names shown printable -------------------
def data_folder(folder: Path) -> Path:
    """A TPMS_DATA folder: the cells FIFOCELL (a FIFO) and ZERO (a link to /dev/zero), each with a valid
    thesis preset, and the presets fifo (a FIFO) and zero (a link to /dev/zero)."""
    (folder / "cells").mkdir(parents=True)
    (folder / "presets").mkdir()
    for name in ("FIFOCELL", "ZERO"):
        preset_file(folder / f"presets/{name}-thesis-draft.json", cell=name, name=f"{name}-thesis-draft")
    os.mkfifo(folder / "cells/FIFOCELL.json")
    os.mkfifo(folder / "presets/fifo.json")
    (folder / "cells/ZERO.json").symlink_to("/dev/zero")
    (folder / "presets/zero.json").symlink_to("/dev/zero")
    return folder


@pytest.mark.parametrize("args, message", [
    (("--preset", "fifo"), "preset fifo.json: not a regular file"),
    (("--preset", "ZERO"), "preset zero.json: not a regular file"),
    (("--cell", "fifocell", "--mode", "thesis", "--quality", "draft"), "cell file FIFOCELL.json: not a regular file"),
    (("--preset", "zero-thesis-draft"), "cell file ZERO.json: not a regular file"),
])
def test_a_fifo_or_a_device_as_preset_or_cell_is_refused_in_one_line_without_blocking(tmp_path, args, message):
    env = dict(os.environ, TPMS_DATA=str(data_folder(tmp_path / "data")))
    one_line(run_cli(*args, "--out", str(tmp_path / "o"), env=env, timeout=60), 2, message)
    for preset in ("fifo", "zero"):  # the same by path
        one_line(run_cli("--preset", str(tmp_path / f"data/presets/{preset}.json"), env=env, timeout=60), 2,
                 f"preset {preset}.json: not a regular file")
    assert not (tmp_path / "o").exists()


def test_a_cell_file_is_bounded_like_a_preset(tmp_path):
    cell = json.loads((ROOT / "core/model/cells/P.json").read_text())
    cell.update(name="BIG", title="x" * 1_100_000)
    (tmp_path / "cells").mkdir()
    (tmp_path / "cells/BIG.json").write_text(json.dumps(cell))
    preset_file(tmp_path / "big.json", cell="BIG")
    one_line(run_cli("--preset", str(tmp_path / "big.json"), "--out", str(tmp_path / "o"),
                     env=dict(os.environ, TPMS_DATA=str(tmp_path)), timeout=60), 2,
             "cell file BIG.json: more than 1,000,000 bytes")


def test_file_names_with_escape_sequences_are_shown_printable(tmp_path):
    preset = tmp_path / "\x1b[2J\x1b[31mevil.json"
    preset.write_text("{not json")
    result = run_cli("--preset", str(preset), "--out", str(tmp_path / "o"))
    one_line(result, 2, "preset \\x1b[2J\\x1b[31mevil.json: cannot be read as JSON")
    assert "\x1b" not in result.stderr
    (tmp_path / "cells").mkdir()
    (tmp_path / "cells/\x1b]0;owned\x07X.json").write_text("{}")
    result = run_cli("--cell", "q", env=dict(os.environ, TPMS_DATA=str(tmp_path)), cwd=tmp_path)
    one_line(result, 2, "unknown cell 'q'; available: P, \\x1b]0;owned\\x07X, BATWING, CLP, D, FRD, IWP, NEOVIUS")
    assert "\x1b" not in result.stderr and "\x07" not in result.stderr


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

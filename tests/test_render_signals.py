"""A signal during ``grow --render`` stops the render at once (Blender renders in a child process the
command kills), exits 128 + the signal with one line, and leaves no temporary folder; a command
killed outright takes its render with it, and the next render removes the folder it left."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("bpy")


def processes_naming(text: str) -> list[int]:
    """The pids of running processes whose command line holds ``text``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if text.encode() in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                pass
    return found


def start_long_render(tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    """A quick growth, then a Cycles render that takes minutes; returns once the render has begun."""
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    command = subprocess.Popen(
        [sys.executable, "-m", "tpms_grower", "grow", "--preset", "P-thesis-draft", "--render", str(tmp_path / "p.png"),
         "--engine", "cycles", "--samples", "4096", "--resolution", "2000x1500", "--out", str(tmp_path / "o")],
        stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=dict(os.environ, TMPDIR=str(temporary)))
    for line in command.stderr:
        if line.startswith("wrote "):
            break
    deadline = time.monotonic() + 60
    while not processes_naming(str(temporary)) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(3)  # Blender is rendering now
    assert command.poll() is None and processes_naming(str(temporary))
    return command, temporary


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_render_within_a_second_with_one_line(tmp_path, signum):
    command, temporary = start_long_render(tmp_path)
    sent = time.monotonic()
    command.send_signal(signum)
    code = command.wait(timeout=30)
    took = time.monotonic() - sent
    rest = command.stderr.read().strip().splitlines()
    assert took < 1.5, took
    assert code == 128 + signum, (code, rest)
    assert rest == [f"tpms_grower: interrupted ({signal.Signals(signum).name}) while rendering: {tmp_path / 'o'}/ is "
                    f"written, no picture"], rest
    assert (tmp_path / "o/report.json").is_file() and not (tmp_path / "p.png").exists()
    assert list(temporary.iterdir()) == [] and processes_naming(str(temporary)) == []


def test_a_killed_command_takes_its_render_with_it_and_the_next_render_removes_its_folder(tmp_path):
    from tpms_grower.core.product.folders import sweep

    command, temporary = start_long_render(tmp_path)
    command.kill()
    command.wait(timeout=30)
    deadline = time.monotonic() + 5
    while processes_naming(str(temporary)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert processes_naming(str(temporary)) == []  # the child died with it
    left = list(temporary.iterdir())
    assert len(left) == 1 and left[0].name.startswith(".tpms-partial-")
    (temporary / ".tpms-partial-not-ours").mkdir()  # a folder the product did not write stays
    (temporary / ".tpms-partial-not-ours/notes.txt").write_text("mine")
    sweep(temporary)  # as the next render does first
    assert [p.name for p in temporary.iterdir()] == [".tpms-partial-not-ours"]

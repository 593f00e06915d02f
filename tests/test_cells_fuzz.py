"""Property-style: random cell files, each a shipped cell with a few of its values replaced, removed,
nudged or retyped, are each refused with one line or grow within the caps -- never a traceback or a
hang, from the command line."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = 200
TIME_LIMIT = 2.0  # seconds per accepted growth (--time-limit), plus writing its files

DRIVER = r'''
import contextlib, copy, io, json, os, random, signal, sys, time
from pathlib import Path

root, runs, limit = Path(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
os.environ["TPMS_DATA"] = str(root)
from tpms_grower.cli import main

rng = random.Random(20261221)
shipped = [json.loads(p.read_text()) for p in sorted(Path(sys.argv[4]).glob("*.json"))]
BAD = [None, True, "x", "", [], {}, [1, "a"], [[0, 0]], float("nan"), float("inf"), -1, 0, 0.5, 10**400, 1e308,
       -1e308, 2**63, {"face": "nowhere"}, ["O", "O", "O"], [0, 0, 0]]

def places(node, path=()):
    """Every (container, key) of the JSON tree, so that one can be replaced or removed."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        yield node, key
        yield from places(value, path + (key,))

def mutated(cell):
    cell = copy.deepcopy(cell)
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        spots = list(places(cell))
        node, key = rng.choice(spots)
        roll = rng.random()
        value = node[key]
        if roll < 0.35:
            node[key] = rng.choice(BAD)
        elif roll < 0.5 and isinstance(node, dict):
            del node[key]
        elif roll < 0.75 and isinstance(value, (int, float)) and not isinstance(value, bool):
            node[key] = value * rng.choice([1 + 1e-3, 1 - 1e-3, 2, 0.5, -1]) + rng.choice([0, 1e-6, 0.125])
        elif roll < 0.85 and isinstance(value, list) and value:
            node[key] = value[:-1] if rng.random() < 0.5 else value + value[-1:]
        else:  # another value of the same tree in its place: a name, a point, a list
            other, other_key = rng.choice(spots)
            node[key] = copy.deepcopy(other[other_key])
    return cell

def alarm(*_):
    raise TimeoutError("hang")

signal.signal(signal.SIGALRM, alarm)
base_preset = json.loads(Path(sys.argv[5]).read_text())
results = []
for i in range(runs):
    name = f"F{i}"
    cell = mutated(rng.choice(shipped))
    if isinstance(cell, dict) and rng.random() < 0.95:
        cell["name"] = name
    if rng.random() < 0.03:
        cell = rng.choice([[], "P", 3, {"name": name}])
    path = root / "cells" / f"{name}.json"
    try:
        path.write_text(json.dumps(cell))
    except (ValueError, OverflowError):  # a value JSON cannot hold
        path.write_text(json.dumps(cell, default=str))
    preset = dict(base_preset, name=name, cell=name)
    preset.pop("expected_particles", None)
    preset.pop("description", None)
    (root / "presets" / f"{name}.json").write_text(json.dumps(preset))
    err = io.StringIO()
    started = time.perf_counter()
    signal.alarm(120)
    try:
        with contextlib.redirect_stderr(err):
            code = main(["grow", "--preset", name, "--out", str(root / "out" / name),
                         "--max-particles", "3000", "--time-limit", str(limit)])
    except BaseException as exc:  # main must never let one out
        code = f"raised {type(exc).__name__}: {exc}"
    signal.alarm(0)
    results.append({"i": i, "code": code, "stderr": err.getvalue(), "seconds": time.perf_counter() - started})
print(json.dumps(results))
'''


def test_random_cells_are_refused_in_one_line_or_grow_within_the_caps(tmp_path):
    for folder in ("cells", "presets", "out", "cwd"):
        (tmp_path / folder).mkdir()
    base = tmp_path / "base.json"  # a short soap schedule: a few levels of each cell
    preset = json.loads((ROOT / "presets/P.json").read_text())
    preset.update(length_levels=preset["length_levels"][:3], subdivided_levels=0)
    base.write_text(json.dumps(preset))
    result = subprocess.run([sys.executable, "-c", DRIVER, str(tmp_path), str(RUNS), str(TIME_LIMIT),
                             str(ROOT / "core/model/cells"), str(base)],
                            capture_output=True, text=True, cwd=tmp_path / "cwd", timeout=1800)
    assert result.returncode == 0, result.stderr[-3000:]
    runs = json.loads(result.stdout)
    assert len(runs) == RUNS
    grown = refused = 0
    defects = [run for run in runs if run["code"] not in (0, 1, 2) or "Traceback" in run["stderr"]
               or "internal error" in run["stderr"]]
    assert not defects, "\n".join(f"{r['i']}: {r['code']} {r['stderr'][-300:]}" for r in defects)
    for run in runs:
        lines = [l for l in run["stderr"].strip().splitlines() if not l.startswith(("level ", "parts: "))]
        assert len(lines) == 1, run
        out = tmp_path / "out" / f"F{run['i']}"
        if run["code"] == 2:
            refused += 1
            assert lines[0].startswith("tpms_grower: error: "), run
            assert not out.exists(), run
        else:
            grown += 1
            assert (out / "report.json").exists(), run
            assert run["seconds"] < TIME_LIMIT + 30, run
    assert list((tmp_path / "cwd").iterdir()) == []
    print(f"{grown} grown, {refused} refused")
    assert grown >= 10 and refused >= 100, (grown, refused)  # both kinds were drawn

"""Property-style: random presets, drawn from the schema's types with out-of-range and wrong-typed
values, are each refused with one line or grow to completion within the caps -- never a traceback, a
hang, or a file written outside --out."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = 200
TIME_LIMIT = 2.0  # seconds per accepted growth (--time-limit), plus writing its files

DRIVER = r'''
import contextlib, io, json, math, random, signal, sys, time
from pathlib import Path
from dataclasses import fields
from tpms_grower.cli import main
from tpms_grower.core.model.settings import BOUNDS, Settings

rng = random.Random(20261216)
root = Path(sys.argv[1])
base = json.loads(Path(sys.argv[2]).read_text())
types = {f.name: f.type for f in fields(Settings)}
BAD = [None, True, "x", [], {}, float("nan"), float("inf"), -1, 0, 10**400, 1e308, -1e308, [1, "a"], 2**31, 2**63]

def drawn(name):
    kind = types[name]
    low, high = BOUNDS.get(name, (1e-4, 1.0))
    roll = rng.random()
    if roll < 0.3:
        return rng.choice(BAD)
    if kind == "int":
        return int(round(math.exp(rng.uniform(math.log(max(low, 1)), math.log(max(high, 2))))))
    if kind == "float":
        return rng.uniform(low, high) if roll < 0.65 else math.exp(rng.uniform(math.log(max(low, 1e-9)), math.log(high)))
    if kind == "str":
        return rng.choice(["P", "D", "p", "soap", "THESIS", "", "Q", "x" * 50])
    return sorted((rng.uniform(0.0005, 0.6) for _ in range(rng.randint(0, 5))), reverse=True)

def alarm(*_):
    raise TimeoutError("hang")

signal.signal(signal.SIGALRM, alarm)
results = []
for i in range(int(sys.argv[3])):
    data = dict(base)
    for name in rng.sample(sorted(types), rng.randint(1, 3)):
        data[name] = drawn(name)
    if rng.random() < 0.05:
        data = rng.choice([[], "P", 3, {"schema_version": 1, "cell": {"a": [1]}}])
    path = root / "presets" / f"{i}.json"
    try:
        path.write_text(json.dumps(data))
    except ValueError:  # a value JSON cannot hold
        path.write_text(json.dumps(data, default=str))
    err = io.StringIO()
    started = time.perf_counter()
    signal.alarm(120)
    try:
        with contextlib.redirect_stderr(err):
            code = main(["grow", "--preset", str(path), "--out", str(root / "out" / str(i)),
                         "--max-particles", "3000", "--time-limit", str(float(sys.argv[4]))])
    except BaseException as exc:  # main must never let one out
        code = f"raised {type(exc).__name__}: {exc}"
    signal.alarm(0)
    results.append({"i": i, "code": code, "stderr": err.getvalue(), "seconds": time.perf_counter() - started})
print(json.dumps(results))
'''


def test_random_presets_are_refused_in_one_line_or_grow_within_the_caps(tmp_path):
    (tmp_path / "presets").mkdir()
    (tmp_path / "out").mkdir()
    work = tmp_path / "cwd"
    work.mkdir()
    result = subprocess.run([sys.executable, "-c", DRIVER, str(tmp_path), str(ROOT / "presets/P-thesis-draft.json"),
                             str(RUNS), str(TIME_LIMIT)], capture_output=True, text=True, cwd=work, timeout=1800)
    assert result.returncode == 0, result.stderr[-3000:]
    runs = json.loads(result.stdout)
    assert len(runs) == RUNS
    grown = refused = 0
    for run in runs:
        lines = [l for l in run["stderr"].strip().splitlines() if not l.startswith(("level ", "parts: "))]
        assert run["code"] in (0, 1, 2), run
        assert "Traceback" not in run["stderr"] and "internal error" not in run["stderr"], run
        assert len(lines) == 1, run
        out = tmp_path / "out" / str(run["i"])
        if run["code"] == 2:
            refused += 1
            assert lines[0].startswith("tpms_grower: error: "), run
            assert not out.exists(), run
        else:
            grown += 1
            assert (out / "report.json").exists(), run
            assert run["seconds"] < TIME_LIMIT + 30, run  # the time limit, then writing at most 3 000 particles
    # nothing written anywhere else: the output folders, the presets, and no hidden left-overs
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cwd", "out", "presets"]
    assert list(work.iterdir()) == []
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        str(r["i"]) for r in runs if r["code"] != 2)
    print(f"{grown} grown, {refused} refused")
    assert grown >= 20 and refused >= 20, (grown, refused)  # both kinds were drawn

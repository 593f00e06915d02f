"""Fingerprints of the CLI's outputs, to check that a change preserves behaviour bit for bit.

    python tools/compare_outputs.py record FILE [PRESET ...]   grow each preset, store fingerprints
    python tools/compare_outputs.py check FILE                 grow them again, compare, exit 1 on a difference

A fingerprint is the SHA-256 of patch.obj, module.obj and growth.csv and every report.json figure
except the timings (keys ending in "seconds").
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_PRESETS = ("P", "D", "P-thesis", "P-thesis-multi", "NEOVIUS", "BATWING", "P-fast", "D-fast")


def untimed(report: dict) -> dict:
    return {k: v for k, v in report.items() if not k.endswith("seconds")}


def fingerprint(preset: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        subprocess.run([sys.executable, "-m", "tpms_grower", "grow", "--preset", preset, "--out", str(out)],
                       check=True, cwd=ROOT)
        prints = {name: hashlib.sha256((out / name).read_bytes()).hexdigest()
                  for name in ("patch.obj", "module.obj", "growth.csv")}
        report = json.loads((out / "report.json").read_text())
        prints["report"] = untimed(report)
        return prints


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] not in ("record", "check"):
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    verb, path = argv[0], Path(argv[1])
    if verb == "record":
        presets = argv[2:] or DEFAULT_PRESETS
        path.write_text(json.dumps({p: fingerprint(p) for p in presets}, indent=1) + "\n")
        print(f"recorded {', '.join(presets)} in {path}")
        return 0
    recorded = json.loads(path.read_text())
    differ = []
    for preset, before in recorded.items():
        before["report"] = untimed(before["report"])
        now = fingerprint(preset)
        for key in before:
            if before[key] != now.get(key):
                if key == "report":
                    keys = sorted(k for k in before[key] if before[key][k] != now[key].get(k))
                    differ.append(f"{preset}: report.json {', '.join(keys)}")
                else:
                    differ.append(f"{preset}: {key}")
        print(f"{preset}: {'identical' if not any(d.startswith(preset + ':') for d in differ) else 'DIFFERENT'}")
    for line in differ:
        print("  " + line)
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

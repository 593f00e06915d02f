"""The Python code blocks of the README and docs/ run as written, each in a fresh process and an empty
working folder (what a reader who pastes one gets)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.M | re.S)


def code_blocks() -> list:
    return [pytest.param(code, id=f"{page.relative_to(ROOT)}-{number}")
            for page in PAGES for number, code in enumerate(BLOCK.findall(page.read_text(encoding="utf-8")), 1)]


def test_the_pages_have_python_blocks():
    assert {p.id.split("-")[0] for p in code_blocks()} >= {"README.md", "docs/scripting.md"}


@pytest.mark.parametrize("code", code_blocks())
def test_a_python_block_runs_as_written(code, tmp_path):
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]

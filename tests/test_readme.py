"""The README's Python example runs as pasted, in a fresh folder."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def python_example() -> str:
    text = README.read_text()
    section = text[text.index("## From Python"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_is_a_front_page() -> None:
    assert len(README.read_text().splitlines()) <= 200
    assert len(python_example().strip().splitlines()) <= 12


def run_as_a_script(folder: Path) -> subprocess.CompletedProcess:
    """The example saved as a file and run: the way that needs the __main__ guard (spawned
    workers import the script again)."""
    script = folder / "example.py"
    script.write_text(python_example())
    return subprocess.run([sys.executable, str(script)], cwd=folder, capture_output=True,
                          text=True, timeout=900)


@pytest.mark.slow
def test_the_python_example_runs_as_pasted(tmp_path) -> None:
    done = run_as_a_script(tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 4 and lines[-1].startswith("retrained: ")
    assert (tmp_path / "runs" / "smoke" / "population.sqlite").is_file()

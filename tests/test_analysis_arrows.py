"""Analysis reads the store (and the files the render part writes) only: it imports no
simulator, task, trainer or renderer, so a report works on a machine without OpenGL."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import darlei.analysis

FORBIDDEN = ("mujoco", "darlei.sim", "darlei.tasks", "darlei.rl", "darlei.render", "torch")


def _imports(path: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names += [node.module] + [f"{node.module}.{a.name}" for a in node.names]
    return names


def test_no_analysis_module_imports_simulation_training_or_rendering():
    files = sorted(Path(darlei.analysis.__file__).parent.glob("*.py"))
    assert len(files) >= 6
    bad = [f"{f.name}: {name}" for f in files for name in _imports(f)
           if any(name == x or name.startswith(x + ".") for x in FORBIDDEN)]
    assert bad == []


def test_the_report_loads_without_mujoco_even_when_mujoco_gl_is_broken():
    code = ("import sys\n"
            "import darlei.analysis.report, darlei.analysis.rundata, darlei.analysis.plots\n"
            "loaded = [m for m in sys.modules if m.split('.')[0] in ('mujoco', 'torch', 'OpenGL')"
            " or m.startswith(('darlei.sim', 'darlei.tasks', 'darlei.render'))]\n"
            "assert not loaded, loaded\n")
    subprocess.run([sys.executable, "-c", code], env={**os.environ, "MUJOCO_GL": "bogus"},
                   check=True, timeout=120)

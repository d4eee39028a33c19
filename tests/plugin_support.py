"""A plugin package pip-installed into the test venv for the length of a test, then removed."""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

PIP = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]


@contextlib.contextmanager
def installed(package: Path, dist: str, scratch: Path) -> Iterator[None]:
    """`package` installed from a copy in `scratch` (so no build files land beside it), offline
    and without build isolation, and uninstalled (distribution `dist`) after."""
    src = scratch / package.name
    shutil.copytree(package, src)
    done = subprocess.run([*PIP, "install", "--no-deps", "--no-build-isolation", "--no-index",
                           str(src)], capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        pytest.fail(f"the plugin {package.name} did not install: {done.stderr[-2000:]}")
    try:
        yield
    finally:
        subprocess.run([*PIP, "uninstall", "-y", dist], capture_output=True, timeout=300)

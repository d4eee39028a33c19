"""What the Ray tests share: Ray worker processes that can import the test modules.

pytest imports a test module by the name of its file (tests/ is on its sys.path, not a
package), and a Ray worker unpickles a job function or a job value by that module name; the
processes of a Ray instance (or a simulated node) started here inherit this process's
environment, so PYTHONPATH gives them tests/ and the repository root.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

TESTS = Path(__file__).resolve().parent


@contextlib.contextmanager
def worker_env(**extra: str) -> Iterator[None]:
    """tests/ and the repository root on PYTHONPATH, and `extra` set, for the Ray processes
    started inside the block; the environment is restored after it."""
    old = {k: os.environ.get(k) for k in ("PYTHONPATH", *extra)}
    path = [str(TESTS), str(TESTS.parent)] + ([old["PYTHONPATH"]] if old["PYTHONPATH"] else [])
    os.environ.update(PYTHONPATH=os.pathsep.join(path), **extra)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

"""What background threads print: a full disk in TensorBoard's writer thread, on a real small
filesystem, leaves the one-line exit-75 message alone; other thread errors still print."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.disk_support import small_disk

FULL_TB = """
import errno, os, sys
if sys.argv[2] == "quiet":
    from darlei.threads import quiet_full_disk_in_threads
    quiet_full_disk_in_threads()
from torch.utils.tensorboard import SummaryWriter
w = SummaryWriter(log_dir=sys.argv[1] + "/tb")
w.add_scalar("a", 1.0, 0)
w.flush()
fd = os.open(sys.argv[1] + "/fill", os.O_WRONLY | os.O_CREAT)
try:
    while True:
        os.write(fd, b"0" * 4096)
except OSError as e:
    assert e.errno == errno.ENOSPC
try:
    for i in range(2000):
        w.add_scalar("train/x", float(i), i)
    w.flush()
except OSError as e:
    print("owner met errno", e.errno)
"""

OTHER = """
import threading
from darlei.threads import quiet_full_disk_in_threads
quiet_full_disk_in_threads()
quiet_full_disk_in_threads()  # once per process is enough; twice does no harm
def boom():
    raise ValueError("a bug in a thread")
t = threading.Thread(target=boom)
t.start()
t.join()
"""


def _python(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": os.getcwd()}, check=False)


@pytest.fixture
def disk(tmp_path: Path):
    with small_disk(tmp_path, "256k") as mount:
        yield mount


def test_a_full_disk_in_tensorboards_thread_prints_no_traceback(disk: Path) -> None:
    loud = _python(FULL_TB, str(disk), "loud")  # what Python does by default
    # the thread's report; the interpreter may exit before it is whole, even before its
    # "Traceback" line (CI once got only "Exception in thread "), so its first words
    assert "Exception in thread" in loud.stderr
    for p in disk.iterdir():
        subprocess.run(["rm", "-rf", str(p)], check=True)
    quiet = _python(FULL_TB, str(disk), "quiet")
    assert quiet.stdout.strip() == "owner met errno 28"  # the owner still stops on it
    assert quiet.stderr == ""


def test_other_thread_errors_still_print() -> None:
    done = _python(OTHER)
    assert "ValueError: a bug in a thread" in done.stderr and done.stderr.count("Traceback") == 1

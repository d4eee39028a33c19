"""Small real filesystems for tests of a full disk: a tmpfs, and an ext4 image with 1 KiB blocks
(smaller than a memory page, which tmpfs never is); skipped where mounting is denied."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest


@contextmanager
def _mounted(mount: Path, argv: list[str], what: str) -> Iterator[Path]:
    """`mount argv... mount`, unmounted after; skipped where mounting `what` is not allowed."""
    if shutil.which("mount") is None:
        pytest.skip("no mount command here")
    mount.mkdir()
    proc = subprocess.run(["mount", *argv, str(mount)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"mounting {what} is not allowed here: {proc.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


@contextmanager
def small_disk(where: Path, size: str) -> Iterator[Path]:
    """A tmpfs of `size` (e.g. '256k', '1m') mounted at where/disk, unmounted after."""
    with _mounted(where / "disk", ["-t", "tmpfs", "-o", f"size={size}", "tmpfs"],
                  "a small tmpfs") as mount:
        yield mount


@contextmanager
def ext4_disk(where: Path, size_mb: int = 24, block: int = 1024) -> Iterator[Path]:
    """An ext4 filesystem of `size_mb` MiB with `block`-byte blocks and no reserved blocks, in
    an image file loop-mounted at where/disk, unmounted after; skipped without mkfs.ext4, root
    or a free loop device."""
    mkfs = shutil.which("mkfs.ext4") or shutil.which("mkfs.ext4", path="/sbin:/usr/sbin")
    if mkfs is None:
        pytest.skip("no mkfs.ext4 here")
    if os.geteuid() != 0:
        pytest.skip("mounting a loop device needs root")
    image = where / "ext4.img"
    with image.open("wb") as f:
        f.truncate(size_mb * 2**20)
    made = subprocess.run([mkfs, "-q", "-m", "0", "-b", str(block), str(image)],
                          capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"mkfs.ext4 failed here: {made.stderr.strip()}")
    try:
        with _mounted(where / "disk", ["-o", "loop", str(image)], "a loop device") as mount:
            yield mount
    finally:
        image.unlink(missing_ok=True)


def leave_free(disk: Path, free: int) -> Path:
    """Fill the disk with one file until `free` bytes are left; its removal frees the space."""
    filler = disk / "filler"
    filler.unlink(missing_ok=True)
    st = os.statvfs(disk)
    left = max(0, st.f_bavail * st.f_frsize - free)
    with filler.open("wb", buffering=0) as f:
        try:  # in chunks: ext4 spends blocks on the file's own extent tree as it grows
            while left > 0:
                left -= f.write(b"\0" * min(left, 2**20))
        except OSError:  # as full as it gets
            pass
    return filler

"""SQLite's -shm file on a filesystem whose blocks are smaller than a memory page.

SQLite maps the -shm file of a WAL store into memory and grows it by writing one byte at the
end of each 4 KiB page (`unixShmMap` in SQLite's os_unix.c). On ext4 with 1 KiB blocks that
allocates one block of the four in each page; on a full disk, the first write into another
through the mapping needs a block the disk does not have, and the kernel answers with SIGBUS:
the command dies ("Bus error", exit 135) where a full disk is one line and exit 75. So on such
a filesystem a store is opened only with room for the -shm to be written, and once SQLite has
made the file, every page of it is allocated (posix_fallocate), with room for the write-ahead
log a transaction may need: SQLite maps the pages it finds and never grows the file itself.
"""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path

PAGE = 4096
"""The page size SQLite grows the -shm by (and the memory page of the machines darlei runs on)."""
REGION = 32 * 1024
"""One region of the -shm: the index of 4096 frames of the write-ahead log."""
FRAMES_PER_REGION = 4096
RESERVE = 4 * REGION
"""What a store's -shm is allocated to at open: a write-ahead log of 16,384 frames (64 MiB of
4 KiB pages), far past the 1000 pages at which SQLite moves it back into the store."""
ROOM = 2 * REGION
"""Free space a store needs before SQLite opens its -shm there (SQLite's own writes of the
first region, then the three blocks of each page it leaves unallocated)."""
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def shm_path(db: Path) -> Path:
    return db.with_name(db.name + "-shm")


def small_blocks(folder: Path) -> bool:
    """Whether the filesystem of `folder` has blocks smaller than a page (ext4 made with
    `-b 1024`), where SQLite's growth of the -shm leaves pages unallocated."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return 0 < st.f_frsize < PAGE


def full_disk(path: Path) -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


def check_room(db: Path) -> None:
    """OSError (ENOSPC, naming the store) when SQLite could not write a new -shm beside `db`
    on a small-block filesystem without running into unallocated pages."""
    folder = Path(db).parent
    if not small_blocks(folder):
        return
    st = os.statvfs(folder)
    if st.f_bavail * st.f_frsize < ROOM:
        raise full_disk(db)


def reserve(db: Path, wal_bytes: int = 0, *, least: int = RESERVE) -> None:
    """Allocate every page of the -shm of `db` (which SQLite has made and mapped): at least
    `least` bytes (a reader: 0, the pages SQLite made), and the index of a write-ahead log of
    `wal_bytes`; OSError (ENOSPC) when the disk has no room for it. Nothing to do on other
    filesystems, or without a -shm."""
    db = Path(db)
    if not small_blocks(db.parent):
        return
    frames = wal_bytes // PAGE + 1
    size = max(least, (frames // FRAMES_PER_REGION + 2) * REGION if wal_bytes else 0)
    shm = shm_path(db)
    try:
        fd = os.open(shm, os.O_RDWR)
    except OSError:
        return  # no -shm (a rollback-journal store) or not ours to write: SQLite says so itself
    try:
        size = max(size, -(-os.fstat(fd).st_size // REGION) * REGION)
        os.posix_fallocate(fd, 0, size)
    except OSError as e:
        if e.errno in FULL_ERRNOS:
            raise full_disk(shm) from None
        # a filesystem without fallocate: SQLite's own growth is all there is
    finally:
        with contextlib.suppress(OSError):
            os.close(fd)

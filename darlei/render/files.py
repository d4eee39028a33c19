"""Pictures and films are written whole or not at all: into a hidden sibling, checked, renamed.

A full disk used to leave a truncated PNG (exit 2) or, worse, a 16 kB MP4 that no player opens
while `darlei render` said where it was (exit 0): ffmpeg reports its failure on its own stderr
and imageio ignores its exit status. Here the file is renamed into place only once written (and,
for a film, read back), a partial one is removed, and a full disk is the OSError ENOSPC that the
command line turns into one line and exit status 75.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Callable
from pathlib import Path

from darlei.render import RenderError

_FULL = {errno.ENOSPC, errno.EDQUOT}
FULL_BELOW = 2**20
"""Free bytes under which a failed write is taken for a full disk (ffmpeg gives no reason)."""


def disk_full(folder: Path) -> bool:
    """Whether the filesystem of `folder` has under FULL_BELOW bytes free."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < FULL_BELOW


def full_error(path: Path) -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


def write_whole(path: Path, write: Callable[[Path], None], what: str) -> Path:
    """Call `write(tmp)` on a hidden sibling of `path` with its suffix, then rename it to `path`.

    The sibling is removed whatever happens; an existing `path` is replaced only by a whole new
    file. OSError ENOSPC (naming `path`) for a full disk, RenderError for anything else.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        tmp.replace(path)
    except OSError as e:
        if e.errno in _FULL or disk_full(path.parent):
            raise full_error(path) from None
        raise RenderError(f"cannot write {what} {path}: {e.strerror or e}") from None
    except (ValueError, RuntimeError) as e:
        if path.parent.is_dir() and disk_full(path.parent):
            raise full_error(path) from None
        raise RenderError(f"cannot write {what} {path}: {e}") from None
    finally:
        with contextlib.suppress(OSError):  # the folder itself could not be made
            tmp.unlink(missing_ok=True)
    return path

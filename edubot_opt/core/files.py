"""Atomic file writes: a temporary file in the target's folder, fsync, ``os.replace``.

An interrupted write (error, Ctrl-C) leaves the previous file untouched and no
temporary file behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO


def write_atomic(path: str | os.PathLike, write: Callable[[IO], None], binary: bool = False,
                 encoding: str = "utf-8") -> Path:
    """Write ``path`` by calling ``write(fh)`` on a temporary file, then rename it into place.

    The new file keeps the permissions of the one it replaces (else the umask default).
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": encoding})
                       ) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        try:
            mode = os.stat(path).st_mode & 0o777
        except FileNotFoundError:
            mask = os.umask(0o022)
            os.umask(mask)
            mode = 0o666 & ~mask  # mkstemp makes 0600 files
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Atomically write ``text`` to ``path``."""
    return write_atomic(path, lambda fh: fh.write(text))

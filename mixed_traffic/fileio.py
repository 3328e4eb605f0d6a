"""Writing files so that a reader never sees half of one: a temporary file, then a rename."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], object], sync: bool = True) -> None:
    """Call ``write(binary_handle)`` on a temporary file beside ``path``, then rename it over ``path``.

    A process killed at any moment leaves either the old file or the new one. ``sync``
    also flushes the data to disk before the rename (against power loss, at some cost).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # what open() would have given, not mkstemp's owner-only 0600
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            if sync:
                os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str, sync: bool = True) -> None:
    """Write ``text`` (UTF-8) atomically; see :func:`atomic_write`."""
    atomic_write(path, lambda handle: handle.write(text.encode("utf-8")), sync=sync)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask

"""Files that survive faults: atomic writes (a temporary file, then a rename), errors that name
the file, the temporaries a killed writer left, and a lock that one process holds on a folder."""

from __future__ import annotations

import errno
import fcntl
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], object], sync: bool = True) -> None:
    """Call ``write(binary_handle)`` on a temporary file beside ``path``, then rename it over ``path``.

    A process killed at any moment leaves either the old file or the new one (and perhaps a
    ``.NAME.*.tmp`` temporary: see :func:`remove_temporaries`). ``sync`` also flushes the data
    to disk before the rename (against power loss, at some cost). A failed write raises the
    :class:`OSError` that caused it (a full disk: ``ENOSPC``) with ``path`` as its filename,
    also where the writer reported it as something else (``torch.save`` raises a
    ``RuntimeError`` of its own when the file's writes fail).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as error:
        raise naming(error, path) from None
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # what open() would have given, not mkstemp's owner-only 0600
        with os.fdopen(fd, "wb") as raw:
            handle = _Recording(raw)
            try:
                write(handle)
            except Exception:
                if handle.error is not None:
                    raise handle.error from None
                raise
            raw.flush()
            if sync:
                os.fsync(raw.fileno())
        os.replace(tmp, path)
    except BaseException as error:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise naming(error, path) from None
        raise


def atomic_write_text(path: str | os.PathLike, text: str, sync: bool = True) -> None:
    """Write ``text`` (UTF-8) atomically; see :func:`atomic_write`."""
    atomic_write(path, lambda handle: handle.write(text.encode("utf-8")), sync=sync)


class _Recording:
    """A binary handle that keeps the first :class:`OSError` its writes raised."""

    def __init__(self, handle: BinaryIO):
        self._handle = handle
        self.error: OSError | None = None

    def write(self, data) -> int:
        try:
            return self._handle.write(data)
        except OSError as error:
            self.error = self.error or error
            raise

    def __getattr__(self, name: str):
        return getattr(self._handle, name)


def naming(error: OSError, path: str | os.PathLike) -> OSError:
    """``error`` with ``path`` as its filename where it names none (a failed write or flush)."""
    if error.filename is not None or error.errno is None:
        return error
    return OSError(error.errno, error.strerror, str(path))


def describe(error: OSError) -> str:
    """One line for ``error``: the file and the cause (``/runs/a/epochs.jsonl: No space left on device``)."""
    cause = (error.strerror or os.strerror(error.errno)) if error.errno else str(error)
    if error.errno == errno.ENOSPC:
        cause += " (the disk is full)"
    return f"{error.filename}: {cause}" if error.filename is not None else cause


def remove_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the ``.NAME.*.tmp`` files that writers killed in :func:`atomic_write` left in ``folder``.

    Only safe where no other process is writing into ``folder`` (hold its :class:`FolderLock`).
    """
    removed = []
    for path in Path(folder).glob(".*.tmp"):
        if path.is_file():
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


class FolderBusy(RuntimeError):
    """Another process holds the folder's lock; ``pid`` is the holder's, as it wrote it (or None)."""

    def __init__(self, folder: Path, pid: int | None):
        self.folder, self.pid = folder, pid
        holder = f"process {pid}" if pid is not None else "another process"
        super().__init__(f"{folder} is in use by {holder}, which holds {folder / FolderLock.NAME}")


class FolderLock:
    """An exclusive ``flock`` on ``FOLDER/run.lock``, which names the holder's pid.

    The kernel releases it when the holder's file is closed, however the process ends (a
    SIGKILL too), so a lock file left behind never blocks anyone: only a live holder does.
    """

    NAME = "run.lock"

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        self._file: BinaryIO | None = None  # a file object, so that the lock goes with it when dropped

    def acquire(self) -> None:
        path = self.folder / self.NAME
        try:
            file = open(path, "a+b", buffering=0)  # held until release
        except OSError as error:
            raise naming(error, path) from None
        try:
            fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            file.seek(0)
            holder = file.read(32).decode("ascii", "replace").strip()
            file.close()
            raise FolderBusy(self.folder, int(holder) if holder.isdigit() else None) from None
        except OSError as error:
            file.close()
            raise naming(error, path) from None
        try:
            file.truncate(0)
            file.write(f"{os.getpid()}\n".encode("ascii"))
        except OSError as error:
            file.close()
            raise naming(error, path) from None
        self._file = file

    def release(self) -> None:
        if self._file is not None:
            self._file.close()  # closing the file releases the lock
            self._file = None

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask

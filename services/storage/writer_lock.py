"""One writer per experiment, enforced by the operating system.

The ledger is exact only if one process writes an experiment's store at a
time. So whoever opens a store to write it first takes an exclusive
``flock`` on a lock file beside it (``state.sqlite.lock``) and holds it for as
long as the store is open; a second writer, in this process or another, is
refused at once with :class:`FolderLocked`, before it has written anything.
The kernel drops the lock when its holder closes it or dies, even by
``kill -9``, so a crash never leaves a stale lock behind. The holder's pid is
written into the file, only so the refusal can name it. Readers (read-only
SQLite connections, the exported Parquet) take no lock.

The coordinator takes one more such lock, on its data folder
(``DATA/.coordinator.lock``): two coordinators on one folder would each
resume its running experiments.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path


class FolderLocked(Exception):
    """Another live process holds the lock; the message names what and that process."""


class WriterLock:
    """An exclusive, non-blocking ``flock`` on ``path``, held until :meth:`release` or exit."""

    def __init__(self, path: Path, refusal: str) -> None:
        """Take the lock or raise :class:`FolderLocked` with ``refusal`` and the holder's pid."""
        self.path = Path(path)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise FolderLocked(f"{refusal} (pid {holder})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd: int | None = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the last descriptor drops the flock
            self._fd = None

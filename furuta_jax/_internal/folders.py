"""Run folders shared by nobody: one lock per folder, no symbolic link followed out of it.

:func:`hold` takes an exclusive lock on the folder itself (``flock`` on its descriptor: no lock file,
and the system releases it when the process ends, however it ends, so a killed run never leaves a
stale lock) and removes
what an earlier killed run left half written there (:func:`furuta_jax._internal.atomic.remove_stale`).
A second run into the same folder is refused while the first one holds it.
"""

from __future__ import annotations

import errno
import os
import weakref
from pathlib import Path

from furuta_jax._internal.atomic import remove_stale

__all__ = ["FolderLock", "hold", "refuse_link", "open_append"]

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
# Folders this process holds: a second hold() of one folder shares the lock (a second flock of the
# same folder would conflict with the first even in one process). Weak: a lock lives as long as a holder.
_HELD: "weakref.WeakValueDictionary[str, FolderLock]" = weakref.WeakValueDictionary()


class FolderLock:
    """An exclusive lock on a folder, held until :meth:`release`, until the object is collected (keep a
    reference while writing: ``lock = hold(out)``) or until the process ends."""

    def __init__(self, folder: Path, fd: int | None):
        self.folder, self.fd, self.count = folder, fd, 1

    def release(self) -> None:
        """Release the lock (after the last of this process's holds of the folder)."""
        self.count -= 1
        if self.count > 0:
            return
        if _HELD.get(str(self.folder)) is self:
            del _HELD[str(self.folder)]
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor releases the flock
            self.fd = None

    def __del__(self) -> None:
        if self.fd is not None:
            try:
                os.close(self.fd)
            except OSError:
                pass
            self.fd = None

    def __enter__(self) -> "FolderLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def hold(folder: str | os.PathLike, *, clean: bool = True) -> FolderLock:
    """Lock ``folder`` (created if missing) for this process, removing stale temporary files (``clean``).

    Raises ``OSError`` (``EBUSY``, naming the folder) if another process holds it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = str(folder.resolve())
    shared = _HELD.get(key)
    if shared is not None and shared.fd is not None:
        shared.count += 1
        return shared
    try:
        import fcntl
    except ImportError:  # no flock (Windows): no lock, the folder is still cleaned
        lock = FolderLock(Path(key), None)
    else:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise OSError(errno.EBUSY, "another furuta-jax run is writing into this folder; wait for it to end "
                          "or choose another --out", str(folder)) from None
        lock = FolderLock(Path(key), fd)
    _HELD[key] = lock
    if clean:
        remove_stale(folder)
    return lock


def refuse_link(path: str | os.PathLike, what: str = "--out") -> None:
    """``OSError`` naming ``path`` if it is a symbolic link (a run never writes or deletes through one)."""
    if os.path.islink(path):
        raise OSError(errno.ELOOP, f"is a symbolic link inside {what}; furuta-jax does not write through links: "
                      "remove it or choose another folder", str(path))


def open_append(path: str | os.PathLike):
    """``path`` opened for appending text (UTF-8), created with mode ``0o666 & ~umask``; a symbolic link
    there is an ``OSError`` naming it, never followed."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | _NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError as e:
        if e.errno == errno.ELOOP:
            refuse_link(path)
        raise
    return os.fdopen(fd, "a", encoding="utf-8")

"""Atomic file replacement: a temporary file beside the target, renamed over it on success.

Temporary names are ``.<name>.partial-<random><suffix>`` (folders ``.<name>.partial-<random>``):
hidden, and recognisable by :func:`remove_stale` after a process was killed (SIGKILL, power loss)
before it could remove them. On SIGINT and SIGTERM the process removes its own
(:mod:`furuta_jax._internal.interrupts`). A temporary file is created with mode ``0o666``, so the
kernel applies the process umask: outputs get the permissions of an ordinary new file, and the
umask is never read or changed (changing it would affect every thread of the process).
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
from pathlib import Path
from typing import Iterator

from furuta_jax._internal import interrupts

__all__ = ["TEMP_MARK", "atomic_path", "temp_folder", "is_temporary", "remove_stale"]

TEMP_MARK = ".partial-"
"""Part of every temporary name (``.map.npz.partial-1a2b3c4d.npz``)."""
_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def _temp_name(folder: Path, name: str, suffix: str) -> Path:
    return folder / f".{name}{TEMP_MARK}{secrets.token_hex(4)}{suffix}"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` (mode ``0o666 & ~umask``).

    ``path`` itself is replaced, never followed: a symbolic link there becomes a regular file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(100):
        tmp = _temp_name(path.parent, path.name, path.suffix or ".tmp")
        with interrupts.tracking(tmp):
            try:
                os.close(os.open(tmp, _FLAGS, 0o666))
                break
            except FileExistsError:
                interrupts.untrack(tmp)
    else:  # pragma: no cover - 100 collisions of 32 random bits
        raise FileExistsError(f"cannot create a temporary file beside {path}")
    try:
        yield tmp
        with interrupts.guarded():
            os.replace(tmp, path)
            interrupts.untrack(tmp)
    finally:
        with interrupts.guarded():
            if os.path.lexists(tmp):
                os.unlink(tmp)
            interrupts.untrack(tmp)


@contextlib.contextmanager
def temp_folder(parent: str | os.PathLike, name: str = "files") -> Iterator[Path]:
    """A temporary folder ``parent/.<name>.partial-<random>``, removed afterwards (also on SIGINT/SIGTERM)."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    for _ in range(100):
        tmp = _temp_name(parent, name, "")
        with interrupts.tracking(tmp, folder=True):
            try:
                os.mkdir(tmp, 0o700)
                break
            except FileExistsError:
                interrupts.untrack(tmp)
    else:  # pragma: no cover
        raise FileExistsError(f"cannot create a temporary folder in {parent}")
    try:
        yield tmp
    finally:
        with interrupts.guarded():
            shutil.rmtree(tmp, ignore_errors=True)
            interrupts.untrack(tmp)


# The temporary names of earlier releases (tempfile.mkstemp: ".map.npz.k3j2h1g0.npz").
_LEGACY = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}(?P<suffix>\.[A-Za-z0-9]+)$")


def is_temporary(name: str) -> bool:
    """Whether a file name is one of :func:`atomic_path`'s or :func:`temp_folder`'s temporary names (or
    one of an earlier release's: ``.<name>.<8 characters><suffix of name>``)."""
    if not name.startswith("."):
        return False
    if TEMP_MARK in name:
        return True
    legacy = _LEGACY.match(name)
    return bool(legacy) and legacy["name"].endswith(legacy["suffix"])


def remove_stale(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files and folders an earlier, killed run left in ``folder`` (not its
    sub-folders; links are removed, never followed) and return them. Call it only while holding the
    folder's lock (:func:`furuta_jax._internal.folders.hold`): another live run's files look the same."""
    folder = Path(folder)
    mine = interrupts.tracked()
    removed = []
    try:
        entries = list(os.scandir(folder))
    except (FileNotFoundError, NotADirectoryError):
        return removed
    for entry in entries:
        if not is_temporary(entry.name) or os.path.abspath(entry.path) in mine:
            continue
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
            removed.append(Path(entry.path))
        except OSError:
            pass  # not ours to remove after all (permissions): left alone
    return removed

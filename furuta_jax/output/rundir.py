"""One run folder for ``furuta-jax map`` and ``furuta-jax tune``: fingerprints, atomic files, resume.

A run is identified by a *fingerprint*: 16 hex digits of the SHA-256 of its settings
(JSON, sorted keys) together with the package version, so files written by another
configuration or another release are never mixed into a result. Every file is written
atomically (``furuta_jax.output.io``): an interrupted run leaves whole files only.

Two kinds of resumable files, with two policies for damage:

- *chunks* (``.npz``, the map's partial results): a chunk that cannot be read, or whose
  arrays have the wrong shapes, is reported in one log line and recomputed; a chunk of
  another fingerprint is silently recomputed. Losing a chunk only costs time.
- *checkpoints* (``.json``, the tuner's state): a malformed checkpoint raises
  ``ValueError`` naming the file and the problem. Silently restarting would discard
  hours of optimisation, so the user decides.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from furuta_jax._internal.folders import hold, refuse_link
from furuta_jax._internal.version import package_version
from furuta_jax.output.io import atomic_path, read_json, write_json

__all__ = ["fingerprint", "save_npz", "RunDir"]


def fingerprint(settings: Mapping[str, Any]) -> str:
    """16 hex digits identifying ``settings`` (a JSON-serialisable mapping) and the package version."""
    text = json.dumps({"settings": dict(settings), "version": package_version()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def save_npz(path: str | os.PathLike, **arrays) -> Path:
    """Write ``arrays`` to a compressed ``.npz`` at ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
    return Path(path)


class RunDir:
    """A run folder whose resumable files carry the run's fingerprint.

    Args:
        path: the folder (created on the first write).
        fingerprint: the run's :func:`fingerprint`.
        log: receives one-line messages (damaged chunks).
    """

    def __init__(self, path: str | os.PathLike, fingerprint: str, *, log: Callable[[str], None] | None = None):
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.log = log or (lambda _m: None)

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    # -- chunks
    def save_chunk(self, name: str, **arrays) -> Path:
        """Write ``name`` (``.npz``) with ``arrays`` and the fingerprint."""
        return save_npz(self.path / name, **arrays, fingerprint=np.array(self.fingerprint))

    def load_chunk(self, name: str, shapes: Mapping[str, tuple[int, ...]],
                   check: Callable[[dict[str, np.ndarray]], str | None] | None = None) -> dict[str, np.ndarray] | None:
        """The arrays ``shapes`` names from chunk ``name``, or ``None`` when it must be recomputed.

        ``None`` without a message when the file is missing or has another fingerprint;
        ``None`` with one log line when it is damaged (unreadable, truncated, bit-flipped,
        missing arrays, wrong shapes, or ``check(arrays)`` names a problem: values out of range,
        another chunk's points). A symbolic link is never followed.
        """
        path = self.path / name
        if path.is_symlink():
            self.log(f"warning: {path} is a symbolic link; recomputing it")
            return None
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as f:
                if str(f["fingerprint"]) != self.fingerprint:
                    return None
                arrays = {k: np.asarray(f[k]) for k in shapes}
        # A damaged zip fails in many ways (BadZipFile, zlib.error, a CRC error, KeyError,
        # ValueError from the npy header, ...); each one only means "recompute this chunk".
        except Exception as e:  # noqa: BLE001
            self.log(f"warning: {path} is damaged ({type(e).__name__}: {e}); recomputing it")
            return None
        bad = [k for k, shape in shapes.items() if arrays[k].shape != tuple(shape)]
        if bad:
            self.log(f"warning: {path} is damaged (wrong shape of {', '.join(bad)}); recomputing it")
            return None
        problem = check(arrays) if check is not None else None
        if problem:
            self.log(f"warning: {path} is damaged ({problem}); recomputing it")
            return None
        return arrays

    def clear(self, pattern: str) -> None:
        """Delete the files matching ``pattern`` in the folder (a fresh run)."""
        if self.path.is_dir() and not self.path.is_symlink():
            for f in self.path.glob(pattern):
                if f.is_file() or f.is_symlink():
                    f.unlink()

    def claim(self, meta_name: str, resume: bool, info: Mapping[str, Any], *, chunks: str) -> None:
        """Take the folder for this run: record ``info`` and the fingerprint in ``meta_name``.

        Without ``resume`` the old ``chunks`` files and meta file are deleted. With ``resume``
        a meta file of another fingerprint is a ``ValueError`` (the folder holds another run).
        """
        refuse_link(self.path, "the run folder")  # its files are deleted: never those of a linked folder
        self._lock = hold(self.path)  # one run per folder, for the life of this object; stale temporary files removed
        meta = self.path / meta_name
        if not resume:
            self.clear(chunks)
            if meta.exists():
                meta.unlink()
        elif meta.exists():
            try:
                old = json.loads(meta.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = {}
            old_fp = old.get("fingerprint") if isinstance(old, dict) else None
            if old_fp != self.fingerprint:
                raise ValueError(f"--resume: the chunks in {self.path} were computed with another configuration "
                                 f"or package version (fingerprint {old_fp} != {self.fingerprint}); rerun without --resume")
        write_json(meta, {"fingerprint": self.fingerprint, **info})

    def release(self) -> None:
        """Release the folder's lock taken by :meth:`claim` (if any)."""
        lock = getattr(self, "_lock", None)
        if lock is not None:
            self._lock = None
            lock.release()

    # -- checkpoints
    def save_checkpoint(self, name: str, state: Mapping[str, Any]) -> Path:
        """Write ``name`` (JSON) with ``state``, the fingerprint and the package version."""
        return write_json(self.path / name, {"fingerprint": self.fingerprint, "version": package_version(), **state})

    def load_checkpoint(self, name: str, checks: Mapping[str, Callable[[Any], str | None]], *,
                        owner: str = "the run's configuration") -> dict[str, Any]:
        """The checkpoint ``name``, checked; ``ValueError`` naming the file and the problem otherwise.

        ``checks`` maps each required key to a function returning ``None`` if its value is
        fine, else a short description of what is wrong. A checkpoint of another fingerprint
        is refused (it does not belong to ``owner``).
        """
        path = self.path / name
        data = read_json(path, "--resume checkpoint")
        if not isinstance(data, dict):
            raise ValueError(f"--resume: {path} is malformed: expected a JSON object, got {type(data).__name__}")
        missing = [k for k in ("fingerprint", *checks) if k not in data]
        if missing:
            raise ValueError(f"--resume: {path} is malformed: missing {', '.join(repr(k) for k in missing)}")
        if data["fingerprint"] != self.fingerprint:
            written = data.get("version")
            by = f" (written by furuta-jax {written}, this is {package_version()})" if written and written != package_version() else ""
            raise ValueError(f"--resume: {path} does not belong to {owner}{by}")
        for key, check in checks.items():
            problem = check(data[key])
            if problem:
                raise ValueError(f"--resume: {path} is malformed: {key} {problem}")
        return data

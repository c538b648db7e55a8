"""Stored step limits (:func:`furuta_jax.sim.step_checks.step_limit`): written with their key and a
checksum, believed on read-back only when intact.

A stored limit is one small JSON file beside the compiled programs: ``{"key": K, "limit": L,
"check": C}`` with ``K`` the digest its file is named after and ``C`` a digest of both. A file that is
unreadable, of another key (copied over another), edited (checksum), or whose limit is not a finite
number > 0 is ignored, and the limit is computed again (and stored again). Only finite limits are
stored: ``inf`` (nothing to size the step by) is cheap to recompute and never believed from disk.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

__all__ = ["read_limit", "write_limit"]


def _check(key: str, limit: float) -> str:
    return hashlib.sha256(f"furuta-jax step limit\n{key}\n{limit!r}".encode()).hexdigest()


def read_limit(path: Path, key: str) -> float | None:
    """The limit (s) stored at ``path`` for ``key``, or ``None`` when it must be computed again."""
    try:
        data = json.loads(path.read_text(encoding="ascii"), parse_constant=lambda c: None)
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(data, dict) or data.get("key") != key:
        return None
    limit = data.get("limit")
    if isinstance(limit, bool) or not isinstance(limit, float) or not (math.isfinite(limit) and limit > 0):
        return None
    return limit if data.get("check") == _check(key, limit) else None


def write_limit(path: Path, key: str, limit: float) -> None:
    """Store ``limit`` (s) for ``key`` at ``path`` atomically (nothing for a non-finite limit or a
    read-only folder)."""
    from furuta_jax._internal.atomic import atomic_path

    limit = float(limit)
    if not (math.isfinite(limit) and limit > 0):
        return
    try:
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps({"key": key, "limit": limit, "check": _check(key, limit)}), encoding="ascii")
    except OSError:
        pass  # a read-only cache: nothing stored

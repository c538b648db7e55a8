"""A JSON object whose last value is a long list, written item by item (never built as one string).

``json.dumps`` of an evaluate output with a million records needs the records as dicts and the
whole text in memory at once (gigabytes); :func:`write_json_items` writes the same text, with
the same indentation as :func:`furuta_jax.output.io.write_json`, one item at a time.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable, Mapping

__all__ = ["write_json_items"]


def write_json_items(path, head: Mapping[str, Any], key: str, items: Iterable[Any]) -> Path:
    """Write ``{**head, key: [*items]}`` as indented JSON (no NaN/inf) atomically, streaming ``items``;
    stamped inside :func:`furuta_jax.output.io.stamped`, as :func:`~furuta_jax.output.io.write_json` is."""
    from furuta_jax.output.io import _STAMPING, atomic_path, stamp

    head = dict(head)
    head.pop(key, None)
    if _STAMPING.get():
        head = stamp(head)
    start = json.dumps(head, indent=2, allow_nan=False)
    start = start[:-1].rstrip() + ("," if head else "") + f"\n  {json.dumps(key)}: ["
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(start)
        empty = True
        for item in items:
            text = json.dumps(item, indent=2, allow_nan=False).replace("\n", "\n    ")
            f.write(("\n    " if empty else ",\n    ") + text)
            empty = False
        f.write("]\n}\n" if empty else "\n  ]\n}\n")
    return Path(path)

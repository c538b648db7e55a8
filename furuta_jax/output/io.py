"""Output and input files of the command-line tool.

Output files are atomic: written to a temporary file in the same folder, then renamed, so
an interrupted run (Ctrl-C, kill) leaves either the old file or the new one, never a
half-written one. They get the permissions of an ordinary new file (``0o666 & ~umask``).

JSON files written while :func:`stamped` is active (the CLI turns it on) carry
``schema_version`` and ``furuta_jax_version`` as their first keys when they hold an
object; :func:`read_json` drops those two keys again, so stamped files read back as before.
"""

from __future__ import annotations

import contextlib
import contextvars
import csv
import io
import json
import os
from pathlib import Path
from typing import Any, Iterator

from furuta_jax._internal.atomic import atomic_path
from furuta_jax._internal.version import package_version
from furuta_jax.output.json_numbers import check_numbers, parse_int

__all__ = ["SCHEMA_VERSION", "STAMP_KEYS", "package_version", "stamp", "stamped", "atomic_path", "write_text",
           "write_json", "write_csv", "read_json", "read_text"]

SCHEMA_VERSION = 1
"""Version of the layout of the JSON files the CLI writes; bumped on incompatible changes."""

STAMP_KEYS = ("schema_version", "furuta_jax_version")
"""Provenance keys added by :func:`stamp`."""

_STAMPING: contextvars.ContextVar[bool] = contextvars.ContextVar("furuta_jax_io_stamping", default=False)


def stamp(obj: Any) -> Any:
    """``obj`` with ``schema_version`` and ``furuta_jax_version`` first (objects only; other values unchanged)."""
    if not isinstance(obj, dict):
        return obj
    rest = {k: v for k, v in obj.items() if k not in STAMP_KEYS}
    return {"schema_version": SCHEMA_VERSION, "furuta_jax_version": package_version(), **rest}


@contextlib.contextmanager
def stamped(on: bool = True) -> Iterator[None]:
    """Within this block :func:`write_json` stamps every JSON object it writes (see :func:`stamp`)."""
    token = _STAMPING.set(on)
    try:
        yield
    finally:
        _STAMPING.reset(token)


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json(path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON (no NaN/inf) atomically; stamped inside :func:`stamped`."""
    if _STAMPING.get():
        obj = stamp(obj)
    return write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def write_csv(path, header: list[str], rows: list[list[Any]]) -> Path:
    """Write a CSV table (header row, then ``rows``) atomically."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return write_text(path, buf.getvalue())


def read_text(path, what: str) -> str:
    """The UTF-8 text of a file; ``ValueError`` names ``what`` (e.g. the option) and the problem."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise ValueError(f"{what}: file not found: {path}") from None
    except IsADirectoryError:
        raise ValueError(f"{what}: {path} is a directory, expected a file") from None
    except OSError as e:
        raise ValueError(f"{what}: cannot read {path}: {e.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{what}: {path} is not UTF-8 text (byte {e.start})") from None


def read_json(path, what: str) -> Any:
    """Parse a UTF-8 JSON file; ``ValueError`` names ``what`` and the problem.

    NaN and infinities are refused; the provenance keys of a stamped object are dropped.
    """
    text = read_text(path, what)

    def refuse(token: str):
        raise ValueError(f"{what}: {token} is not a number JSON allows ({path})")

    try:
        data = json.loads(text, parse_constant=refuse, parse_int=parse_int)
    except json.JSONDecodeError as e:
        raise ValueError(f"{what}: not valid JSON ({path}: line {e.lineno}: {e.msg})") from None
    except RecursionError:
        raise ValueError(f"{what}: {path} is nested too deeply") from None
    check_numbers(data, what, path)
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if k not in STAMP_KEYS}
    return data

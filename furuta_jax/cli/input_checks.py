"""Checks of a command's options against each other, before any work: an output that would overwrite an input.

``--out`` equal to ``--cases`` (or a gains or settings file) would replace the input with the
results; an output folder replaces the files it writes (``DIR/summary.json``, ``DIR/tuned.json``,
...), so an input stored there under such a name is refused too.
"""

from __future__ import annotations

import fnmatch
import os
from pathlib import Path

from furuta_jax.cli.options import CliError

__all__ = ["INPUT_OPTIONS", "WRITTEN", "check_out_apart"]

INPUT_OPTIONS = {"evaluate": ("cases", "gains", "config", "plant_file"), "map": ("gains", "config", "plant_file"),
                 "tune": ("config", "plant_file"), "reproduce": ("config", "plant_file"),
                 "animate": ("gains", "config", "plant_file"), "export": ("gains", "plant"),
                 "identify": ("data", "check", "plant_file"), "excite": ("plant_file",)}
"""The file inputs (argument names) of each command."""

WRITTEN = {
    "map": ("summary.json", "*/map.npz", "*/map.png", "*/map.svg", "*/map.pdf", "*/points.json", "*/chunks/*"),
    "tune": ("config.json", "log.jsonl", "checkpoint.json", "tuned.json", "comparison.md", "loss.png", "loss.svg",
             "loss.pdf", "*.lock"),
    "reproduce": ("table1*", "sensitivity.json", "report.md", "fig*"),
    "identify": ("plant.json", "report.md", "*.png"),
    "export": ("furuta_controller.*",),
}
"""The files a folder output holds (patterns relative to the folder), per command."""


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.absolute().resolve() == b.absolute().resolve()


def _inputs(args, command: str):
    for name in INPUT_OPTIONS.get(command, ()):
        value = getattr(args, name, None)
        for path in value if isinstance(value, list) else [value]:
            if path:
                yield f"--{name.replace('plant_file', 'plant')}", Path(path)


def check_out_apart(args, command: str) -> None:
    """Raise ``CliError`` if ``--out`` is one of the command's input files, or (a folder output)
    would overwrite one: an input inside DIR under a name the command writes there."""
    out = Path(args.out)
    folder = command in WRITTEN
    for option, path in _inputs(args, command):
        if _same(path, out):
            raise CliError(f"--out: {args.out} is also {option}; the output would overwrite the input: "
                           f"write the results elsewhere")
        if not folder:
            continue
        try:
            inside = path.absolute().resolve().relative_to(out.absolute().resolve())
        except ValueError:
            continue
        if any(fnmatch.fnmatch(inside.as_posix(), pattern) for pattern in WRITTEN[command]):
            raise CliError(f"--out: {option} {path} is a file that {command} writes into {args.out}; it would be "
                           f"overwritten: move it or write the results elsewhere")

"""Write an exported controller's files (written atomically, one target at a time)."""

from __future__ import annotations

from pathlib import Path

from furuta_jax.output.io import write_text
from furuta_jax.export.laws import build_program
from furuta_jax.export.program import render_c, render_python
from furuta_jax.export.step import SampledController

__all__ = ["TARGETS", "write_controller"]

TARGETS = ("c", "python")
"""Export targets: ``c`` (furuta_controller.h and .c, C99) and ``python`` (furuta_controller.py)."""


def write_controller(sampled: SampledController, target: str, out) -> list[Path]:
    """Write ``sampled`` for ``target`` into the folder ``out`` (created if missing); the paths written."""
    if target not in TARGETS:
        raise ValueError(f"--target must be one of {list(TARGETS)}; got {target!r}")
    program = build_program(sampled)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if target == "c":
        header, source = render_c(program)
        files = {"furuta_controller.h": header, "furuta_controller.c": source}
    else:
        files = {"furuta_controller.py": render_python(program)}
    written = []
    for name, text in files.items():
        write_text(out / name, text)
        written.append(out / name)
    return written

"""Replay recorded angle readings through an exported C controller: a bench check before the rig.

The replay program reads ``n`` and then ``n`` lines ``phi1 phi2`` (rad) on stdin, feeds them to
``furuta_controller_step`` one sample at a time (``furuta_controller_init`` on the first) and
prints each torque (N m), then the sample period ``FURUTA_CONTROLLER_TS`` (s), with 17 digits.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np

__all__ = ["REPLAY_MAIN", "find_compiler", "replay_c"]

REPLAY_MAIN = r"""/* Replays angle readings (stdin: n, then n lines "phi1 phi2") through the exported controller. */
#include <stdio.h>
#include "furuta_controller.h"

int main(void)
{
    int n, k;
    double p1, p2;
    furuta_controller c;
    if (scanf("%d", &n) != 1) return 1;
    for (k = 0; k < n; ++k) {
        if (scanf("%lf %lf", &p1, &p2) != 2) return 1;
        if (k == 0) furuta_controller_init(&c, p1, p2);
        printf("%.17g\n", furuta_controller_step(&c, p1, p2));
    }
    printf("%.17g\n", FURUTA_CONTROLLER_TS);
    return 0;
}
"""
"""C99 source of the replay program (``main``), to be compiled with ``furuta_controller.c``."""

# -ffp-contract=off: no fused multiply-adds, so every product and sum rounds as written (as in Python)
_FLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off"]


def find_compiler() -> str | None:
    """Path of a C compiler on this machine (cc, gcc or clang), or None."""
    return shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def replay_c(folder, readings, compiler: str | None = None) -> tuple[np.ndarray, float]:
    """Compile the replay program against the C export in ``folder`` and run ``readings`` through it.

    Args:
        folder: folder holding ``furuta_controller.h`` / ``.c`` (:func:`~furuta_jax.export.write_controller`).
        readings: (n, 2) angle readings phi1, phi2 (rad), one row per sample.
        compiler: the C compiler; default :func:`find_compiler`.

    Returns:
        (torques (n,) in N m, the controller's sample period in s).
    """
    compiler = compiler or find_compiler()
    if compiler is None:
        raise ValueError("replay_c needs a C compiler (cc, gcc or clang) on the PATH")
    readings = np.asarray(readings, dtype=float)
    if readings.ndim != 2 or readings.shape[1] != 2 or not len(readings):
        raise ValueError(f"readings must have shape (n, 2) with n >= 1; got {readings.shape}")
    folder = Path(folder)
    (folder / "replay_main.c").write_text(REPLAY_MAIN)
    exe = folder / "replay"
    subprocess.run([compiler, *_FLAGS, f"-I{folder}", "-o", str(exe), str(folder / "replay_main.c"),
                    str(folder / "furuta_controller.c"), "-lm"], check=True, capture_output=True, text=True)
    text = f"{len(readings)}\n" + "\n".join(f"{p1!r} {p2!r}" for p1, p2 in readings.tolist()) + "\n"
    out = subprocess.run([str(exe)], input=text, check=True, capture_output=True, text=True).stdout.split()
    return np.array([float(v) for v in out[:-1]]), float(out[-1])

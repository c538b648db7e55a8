"""Signal trials: start a ``furuta-jax`` command, send SIGINT or SIGTERM at a moment, judge how it ended.

A moment is a delay in seconds after the start, ``"startup"`` (the first instant furuta-jax's handler is
in place, a few tens of ms after the interpreter starts), ``"compile"`` (right after the command's
``compiling ...`` line on stderr, so not with ``--no-progress``) or ``"writing"`` (as soon as a temporary ``.partial-`` file appears under
the output folder). Used by ``tests/test_faults_signals.py`` and ``experiments/signal_trials.py``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXPECTED = {signal.SIGINT: 130, signal.SIGTERM: 143}
BAD_WORDS = ("Traceback", "Exception ignored", "terminate called", "Fatal Python error", "Segmentation", "Aborted")


def command_env(cache: str | os.PathLike | None = None) -> dict[str, str]:
    """The environment of a trial: this checkout importable, the compile cache at ``cache`` (None: off)."""
    return dict(os.environ, PYTHONPATH=str(ROOT), FURUTA_JAX_CACHE_DIR="" if cache is None else str(cache))


def temporary_files(folder: Path) -> list[str]:
    """The temporary names (``.partial-``) under ``folder``."""
    return sorted(str(p) for p in folder.rglob("*") if ".partial-" in p.name) if folder.exists() else []


def incomplete_files(folder: Path) -> list[str]:
    """The files under ``folder`` that cannot be read back whole (JSON, npz, PNG, CSV and Markdown)."""
    import numpy as np

    bad = []
    for p in sorted(folder.rglob("*")) if folder.exists() else []:
        if not p.is_file():
            continue
        try:
            if p.suffix == ".json":
                json.loads(p.read_text(encoding="utf-8"))
            elif p.suffix == ".npz":
                with np.load(p, allow_pickle=False) as f:
                    for k in f.files:
                        f[k]
            elif p.suffix == ".png":
                from PIL import Image

                with Image.open(p) as im:
                    im.load()
            elif p.suffix in (".md", ".csv", ".jsonl"):
                p.read_text(encoding="utf-8")
        except Exception as e:  # noqa: BLE001 - any failure to read means the file is not whole
            bad.append(f"{p}: {type(e).__name__}")
    return bad


def handler_installed(pid: int) -> bool | None:
    """Whether process ``pid`` catches SIGTERM (furuta-jax's handler is in place; Python alone leaves it
    at the default), from ``/proc``; ``None`` where that cannot be read."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except (OSError, ValueError):
        return None
    return None


def _wait_for_handler(proc: subprocess.Popen, limit: float) -> bool:
    end = time.monotonic() + limit
    while time.monotonic() < end and proc.poll() is None:
        if handler_installed(proc.pid):
            return True
        time.sleep(0.0005)
    return False


def _wait_for_writing(out: Path, proc: subprocess.Popen, limit: float) -> bool:
    end = time.monotonic() + limit
    while time.monotonic() < end and proc.poll() is None:
        if temporary_files(out):
            return True
        time.sleep(0.002)
    return False


def trial(args: list[str], out: Path, moment, signum: int, *, cache=None, timeout: float = 180.0) -> dict:
    """Run ``furuta-jax ARGS`` (``--out`` is ``out``), signal it at ``moment``; the judged outcome.

    Returns the return code, the stderr lines, whether it ended as it should (``ok``: the status of the
    signal, the interrupt line last, no traceback or crash, no temporary file left, every file whole),
    whether the signal landed (``hit``: False when the command had finished before it, or the moment
    never came), whether the handler was in place then (``handler_installed``: before it, the
    interpreter's own start-up handles the signal) and how many seconds after the start it was sent."""
    cmd = [sys.executable, "-m", "furuta_jax.cli", *args]
    start = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=command_env(cache), text=True)
    lines: list[str] = []
    compiling, ended = threading.Event(), threading.Event()

    def read():
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))
            if line.startswith("compiling"):
                compiling.set()
        ended.set()  # stderr closed: the process is ending
        compiling.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    if moment == "compile":
        came = compiling.wait(timeout) and not ended.is_set()  # no compiling line: the moment never came
    elif moment == "writing":
        came = _wait_for_writing(out, proc, timeout)
    elif moment == "startup":
        came = _wait_for_handler(proc, timeout)
    else:
        time.sleep(float(moment))
        came = True
    sent_at = time.monotonic() - start
    hit = came and proc.poll() is None
    handler = handler_installed(proc.pid) if hit else None
    if hit:
        proc.send_signal(signum)
    try:
        proc.wait(timeout)
    finally:
        proc.kill()
    reader.join(5)
    text = "\n".join(lines)
    left, broken = temporary_files(out), incomplete_files(out)
    if hit:
        ok = (proc.returncode == EXPECTED[signum] and bool(lines) and "(files already written are complete)" in lines[-1]
              and text.count("(files already written are complete)") == 1
              and not any(w in text for w in BAD_WORDS) and not left and not broken)
    else:
        ok = proc.returncode == 0 and not left and not broken
    return {"moment": moment, "signal": signal.Signals(signum).name, "sent_at_s": round(sent_at, 3), "hit": hit,
            "handler_installed": handler,
            "returncode": proc.returncode, "ok": ok, "last_line": lines[-1] if lines else "", "n_lines": len(lines),
            "temporary_left": left, "incomplete": broken,
            "crash_words": [w for w in BAD_WORDS if w in text]}

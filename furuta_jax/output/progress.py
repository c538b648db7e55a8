"""One progress reporter for long commands (``map``, ``tune``) on stderr.

:class:`Progress` prints ``label: [#####-----] done/total unit (pct %) | rate | ETA | elapsed``
plus an optional tail (e.g. the loss). On a terminal the line is redrawn in place;
otherwise one line is printed at most every ``interval`` seconds and at the end.
:func:`compile_notice` prints one line before a long XLA compilation, once per process
and key. Callers create both only after their inputs are validated, so a progress line
is never followed by an input error.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Hashable, TextIO

__all__ = ["Progress", "compile_notice", "hms"]

_ANNOUNCED: set = set()


def hms(seconds: float) -> str:
    """``m:ss`` (or ``h:mm:ss`` from an hour) for a number of seconds."""
    s = int(round(seconds))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:d}:{s % 60:02d}"


def _stream(file: TextIO | None) -> TextIO:
    return sys.stderr if file is None else file


class Progress:
    """A one-line progress bar: items done of ``total``, items/s over this session, ETA.

    Args:
        total: items in the whole run (including those resumed from files).
        label: printed first (e.g. the controller).
        unit: the items' name (``"points"``, ``"steps"``).
        file: text stream (default ``sys.stderr``). enabled: ``False`` prints nothing.
        interval: seconds between lines when ``file`` is not a terminal.
        per_item: ``(k, name)``: also show the rate of ``k`` sub-items per item (``(M, "sims")``).
    """

    def __init__(self, total: int, label: str = "", *, unit: str = "points", file: TextIO | None = None,
                 enabled: bool = True, interval: float = 5.0, per_item: tuple[float, str] | None = None):
        self.total, self.label, self.unit, self.enabled = int(total), label, unit, enabled
        self.per_item = per_item
        self.file = _stream(file)
        self.tty = bool(getattr(self.file, "isatty", lambda: False)())
        self.interval = 0.0 if self.tty else interval
        self.start = time.perf_counter()
        self._last = -math.inf
        self.line = ""

    def format(self, done: int, computed: int, elapsed: float, tail: str = "", rate: float | None = None) -> str:
        """The line for ``done`` items in total, ``computed`` of them in ``elapsed`` s of this session;
        ``rate`` (items/s) replaces computed / elapsed for the rate and the ETA (e.g. without a compilation)."""
        if rate is None:
            rate = computed / elapsed if elapsed > 0 and computed > 0 else float("nan")
        pct = 100.0 * done / self.total if self.total else 100.0
        width = 24
        fill = min(width, int(round(width * done / self.total))) if self.total else width
        bar = "#" * fill + "-" * (width - fill)
        known = rate == rate and rate > 0
        eta_s = hms(max(self.total - done, 0) / rate) if known else "?"
        rate_s = f"{rate:,.1f} {self.unit}/s" if known else f"- {self.unit}/s"
        if self.per_item and self.per_item[0] > 1 and known:
            rate_s += f" ({rate * self.per_item[0]:,.0f} {self.per_item[1]}/s)"
        prefix = f"{self.label}: " if self.label else ""
        line = f"{prefix}[{bar}] {done}/{self.total} {self.unit} ({pct:5.1f} %) | {rate_s} | ETA {eta_s} | {hms(elapsed)} elapsed"
        return line + (f" | {tail}" if tail else "")

    def update(self, done: int, computed: int, final: bool = False, tail: str = "", rate: float | None = None) -> None:
        """Report ``done`` items in total, ``computed`` of them in this session; ``final`` ends the line;
        ``rate``: see :meth:`format`."""
        now = time.perf_counter()
        self.line = self.format(done, computed, now - self.start, tail, rate)
        if not self.enabled or (not final and now - self._last < self.interval):
            return
        self._last = now
        if self.tty:
            self.file.write("\r" + self.line + ("\n" if final else ""))
        else:
            self.file.write(self.line + "\n")
        self.file.flush()


def compile_notice(key: Hashable, what: str, seconds: float, *, file: TextIO | None = None,
                   enabled: bool = True) -> bool:
    """Print ``compiling WHAT (first run takes ~N s)…`` once per process and ``key``.

    Call it right before the first call of a jitted function that has not been compiled
    for ``key`` (its static settings and shapes) in this process; returns whether it printed.
    """
    if key in _ANNOUNCED:
        return False
    _ANNOUNCED.add(key)  # also when silent: the compilation happens either way
    if not enabled:
        return False
    stream = _stream(file)
    stream.write(f"compiling {what} (first run takes ~{seconds:.0f} s)…\n")
    stream.flush()
    return True

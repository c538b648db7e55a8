"""Matplotlib's first-figure cost paid in the background: :func:`start_figure_warmup`.

The first figure of a process costs about 0.7 s of CPU time more than the next one: importing
matplotlib, loading the font list and the fonts, building the mathtext parser and the PNG
writer. A command that computes first and draws at the end (``furuta-jax map``) starts this
warm-up in a thread before its computation; XLA compiles and runs with Python's global lock
released, so on a machine with a free core the warm-up costs no wall time; it waits for the next
compilation to begin (a ``jax.monitoring`` event) so as not to slow the tracing. The thread draws a
small stand-in figure into memory with the same kinds of artists (a ``pcolormesh`` of
statuses, a contour, markers, an annotation, mathtext labels, a legend, ``tight_layout``,
PNG); nothing is written and no global setting is changed, so the real figures come out
byte for byte the same. Matplotlib is not thread-safe: call :meth:`FigureWarmup.wait`
before drawing.
"""

from __future__ import annotations

import threading

__all__ = ["FigureWarmup", "start_figure_warmup"]


def _draw_stand_in(fmt: str) -> None:
    import io

    import numpy as np
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from furuta_jax.output.figure import label

    fig = Figure(figsize=(2.0, 1.6))
    ax = fig.subplots()
    x = np.linspace(-1.0, 1.0, 4)
    codes = np.add.outer(np.arange(4.0), np.arange(4.0)) % 3
    cmap = ListedColormap(["#1b9e77", "#d95f02", "#7570b3"])
    ax.pcolormesh(x, x, codes, shading="nearest", cmap=cmap, norm=BoundaryNorm(np.arange(-0.5, 3), cmap.N))
    ax.contour(x, x, (codes == 0).astype(float), levels=[0.5], colors="white", linestyles="--")
    ax.plot(0.0, 0.0, marker="*", mfc="white", mec="black", ls="none")
    ax.annotate("IC", (0.0, 0.0), xytext=(6, 6), textcoords="offset points", fontsize=8,
                bbox=dict(boxstyle="round,pad=0.15", fc="white", alpha=0.75, lw=0))
    ax.set_xlabel(label("phi1", suffix="(0)"))
    ax.set_ylabel(label("phi2dot", suffix="(0)"))
    ax.set_title("warm-up", fontsize=10)
    ax.legend(handles=[Patch(color="#1b9e77", label="a"), Line2D([], [], ls="--", label="b")], loc="upper left",
              bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False, title="status", title_fontsize=7)
    fig.suptitle("warm-up\nwarm-up", fontsize=8)
    fig.tight_layout()
    fig.savefig(io.BytesIO(), format=fmt, dpi=20)


_LOWERED = "/jax/core/compile/jaxpr_to_mlir_module_duration"
"""The ``jax.monitoring`` event recorded when a program is lowered, just before XLA compiles it
(or reads it from the persistent cache)."""


class FigureWarmup:
    """A figure warm-up (:func:`start_figure_warmup`): a thread that draws a stand-in figure once
    it is let go (at the next XLA compilation, or at :meth:`wait`)."""

    def __init__(self, fmt: str = "png", *, at_next_compile: bool = True):
        self._go = threading.Event()
        self._listener = None
        if at_next_compile:
            import jax

            def listener(event: str, duration_secs: float, **kwargs) -> None:
                if event == _LOWERED:
                    self._go.set()

            self._listener = listener
            jax.monitoring.register_event_duration_secs_listener(listener)
        else:
            self._go.set()
        self._thread = threading.Thread(target=self._run, args=(fmt,), name="furuta-jax-figure-warmup", daemon=True)
        self._thread.start()

    def _run(self, fmt: str) -> None:
        self._go.wait()
        try:
            _draw_stand_in(fmt)
        except Exception:  # only a warm-up: the real figure reports any problem itself
            pass

    def wait(self) -> None:
        """Let the warm-up go if it has not started and block until it has finished (call it
        before drawing: matplotlib is not thread-safe)."""
        self._go.set()
        self._thread.join()
        if self._listener is not None:
            import jax

            jax.monitoring.unregister_event_duration_listener(self._listener)
            self._listener = None


def start_figure_warmup(fmt: str = "png", *, at_next_compile: bool = True) -> FigureWarmup:
    """Warm matplotlib up in a background thread for figures in format ``fmt`` (``"png"``,
    ``"svg"`` or ``"pdf"``); call ``.wait()`` on the result before drawing.

    ``at_next_compile``: start drawing when JAX next lowers a program, i.e. when XLA starts
    compiling with Python's lock released, so the warm-up does not slow the Python work of
    tracing (``False``: start at once)."""
    return FigureWarmup(fmt, at_next_compile=at_next_compile)

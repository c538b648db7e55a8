"""Figures without pyplot (no global backend or figure registry is touched), one way to save
them (:func:`save_figure`, PNG, SVG or PDF) and one symbol style for every axis label
(:func:`label`: mathtext symbols with units, e.g. ``arm angle $\\varphi_1$ (rad)``)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

__all__ = ["FIGURE_FORMATS", "DEFAULT_DPI", "FigureOptions", "QUANTITIES", "subplots", "figure", "save_figure",
           "symbol", "label"]

FIGURE_FORMATS = ("png", "svg", "pdf")
"""File formats a figure is written in (``--format``); svg and pdf are vector formats."""
DEFAULT_DPI = 110
"""Resolution of figures when none is asked for (dots per inch)."""
_MAX_DPI = 1200

QUANTITIES = {
    "t": ("time", "t", "s"),
    "phi1": ("arm angle", r"\varphi_1", "rad"),
    "phi1dot": ("arm rate", r"\dot\varphi_1", "rad/s"),
    "phi2": ("pendulum angle", r"\varphi_2", "rad"),
    "phi2dot": ("pendulum rate", r"\dot\varphi_2", "rad/s"),
    "u": ("control torque", "u", "N m"),
    "sigma": ("sliding variable", r"\sigma", None),
    "d1": ("lumped disturbance", "d_1", r"rad/s$^2$"),
    "d2": ("lumped disturbance", "d_2", r"rad/s$^2$"),
}
"""name -> (description, mathtext symbol without ``$``, unit or None): the one source of axis labels."""


@dataclasses.dataclass(frozen=True)
class FigureOptions:
    """How a command writes its figures (``--format``, ``--dpi``).

    Attributes:
        format: ``"png"`` (raster), ``"svg"`` or ``"pdf"`` (vector; ``dpi`` then sets only the
            resolution of embedded raster parts such as map heatmaps).
        dpi: dots per inch, 10 to 1200; ``None``: :data:`DEFAULT_DPI`.
    """

    format: str = "png"
    dpi: int | None = None

    def __post_init__(self):
        if self.format not in FIGURE_FORMATS:
            raise ValueError(f"format must be one of {list(FIGURE_FORMATS)}; got {self.format!r}")
        if self.dpi is not None and (isinstance(self.dpi, bool) or not isinstance(self.dpi, int)
                                     or not 10 <= self.dpi <= _MAX_DPI):
            raise ValueError(f"dpi must be an integer from 10 to {_MAX_DPI} (dots per inch); got {self.dpi!r}")

    def path(self, folder: str | os.PathLike, stem: str) -> Path:
        """``folder/stem.<format>``, e.g. ``out/fig3_ic1.svg``."""
        return Path(folder) / f"{stem}.{self.format}"


def subplots(*args: Any, figsize=None, **kwargs: Any):
    """``(figure, axes)`` like ``pyplot.subplots``, on a standalone ``matplotlib.figure.Figure``
    (saved with the Agg canvas; nothing to close)."""
    fig = figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)


def figure(figsize=None):
    """A standalone ``matplotlib.figure.Figure`` (no pyplot); ``figsize`` in inches."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def save_figure(fig, path: str | os.PathLike, *, dpi: int | None = None) -> Path:
    """Write ``fig`` to ``path`` atomically, in the format its suffix names (.png, .svg, .pdf).

    ``dpi``: dots per inch (``None``: :data:`DEFAULT_DPI`). Raises ``ValueError`` for another suffix.
    """
    from furuta_jax.output.io import atomic_path

    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure path must end in one of {[f'.{f}' for f in FIGURE_FORMATS]}; got {str(path)!r}")
    FigureOptions(fmt, dpi)  # validates dpi
    metadata = {"Creator": "furuta-jax"} if fmt in ("svg", "pdf") else None
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi or DEFAULT_DPI, format=fmt, metadata=metadata)
    return path


def symbol(name: str, suffix: str = "") -> str:
    """The mathtext symbol of a quantity, e.g. ``symbol("phi1", "(0)") == "$\\varphi_1(0)$"``."""
    return f"${QUANTITIES[name][1]}{suffix}$"


def label(name: str, *, suffix: str = "", description: bool = True) -> str:
    """An axis label in the shared style: description, symbol and unit, e.g.
    ``label("phi2dot") == "pendulum rate $\\dot\\varphi_2$ (rad/s)"`` (``description=False``:
    ``"$\\dot\\varphi_2$ (rad/s)"``)."""
    text, _, unit = QUANTITIES[name]
    out = f"{text} {symbol(name, suffix)}" if description else symbol(name, suffix)
    return f"{out} ({unit})" if unit else out

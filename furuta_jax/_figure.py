"""Figures without pyplot: no global backend or figure registry is touched."""

from __future__ import annotations

from typing import Any


def subplots(*args: Any, figsize=None, **kwargs: Any):
    """``(figure, axes)`` like ``pyplot.subplots``, on a standalone ``matplotlib.figure.Figure``
    (saved with the Agg canvas; nothing to close)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)

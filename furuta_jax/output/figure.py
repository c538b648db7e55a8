"""Figures without pyplot (no global backend or figure registry is touched), one way to save
them (:func:`save_figure`, PNG, SVG or PDF) and one symbol style for every axis label
(:func:`label`: mathtext symbols with units, e.g. ``arm angle $\\varphi_1$ (rad)``), and the
one line of run settings every figure carries (:func:`run_subtitle`: plant, torque limit, sample
period, encoder, noise) with the torque panels' limit lines (:func:`torque_limit_lines`)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

__all__ = ["FIGURE_FORMATS", "DEFAULT_DPI", "FigureOptions", "QUANTITIES", "subplots", "figure", "save_figure",
           "symbol", "label", "run_subtitle", "torque_limit_lines", "TORQUE_LIMIT_LABEL"]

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


TORQUE_LIMIT_LABEL = "\u00b1u_max"
"""Legend label of the dashed torque-limit lines of every torque panel (:func:`torque_limit_lines`)."""


def _short(v: float) -> str:
    return f"{float(v):.4g}"


def run_subtitle(rig=None, *, variations: bool | str | None = True, disturbance: bool | None = None) -> str:
    """The settings line of a figure: which plant, which torque limit, which sample period and sensors.

    Every figure of the project (reproduce's Figs. 3-6 and their budget versions, the maps, the
    tuner's loss figure, the animation frames) carries this line, so two figures of runs at
    different settings never look alike.

    Args:
        rig: the run's :class:`~furuta_jax.rig.RigSettings` (``None``: all off).
        variations: ``True``: the plant with the paper's parameter variations ("varied"),
            ``False``: the nominal plant, a string: that description of the plant (e.g.
            ``"scaled per case"``), ``None``: no word on it.
        disturbance: add "disturbances on" / "off" (``None``: left out).

    Returns:
        e.g. ``"paper plant (varied), disturbances on, u_max 2 N m, Ts 1 ms, 4096 counts/rev,
        noise std 0.00153 rad"``. The plant is the preset's when the rig names one
        (``"preset qube_servo2 plant (varied)"``). Settings that are off are left out, except the
        torque limit: without ``u_max`` the line says "unlimited torque" (or the motor's voltage
        limit when a DC motor is in the loop).
    """
    from furuta_jax.rig import RigSettings

    rig = RigSettings() if rig is None else rig
    if rig.plant_file is not None:
        import os

        plant = f"plant file {os.path.basename(rig.plant_file)}"
    else:
        plant = f"preset {rig.preset} plant" if rig.preset is not None else "paper plant"
    if variations is True or variations is False:
        plant += " (varied)" if variations else " (nominal)"
    elif variations:
        plant += f" ({variations})"
    parts = [plant]
    if disturbance is not None:
        parts.append(f"disturbances {'on' if disturbance else 'off'}")
    if rig.u_max is not None:
        parts.append(f"u_max {_short(rig.u_max)} N m")
    elif rig.motor is not None:
        parts.append(f"torque limited by the motor's {_short(rig.motor[4])} V")
    else:
        parts.append("unlimited torque")
    if rig.slew_rate is not None:
        parts.append(f"slew rate {_short(rig.slew_rate)} N m/s")
    if rig.friction is not None and any(rig.friction):
        parts.append("joint friction")
    if rig.ts is not None:
        ts = float(rig.ts)
        parts.append(f"Ts {_short(ts * 1e3)} ms" if ts < 1.0 else f"Ts {_short(ts)} s")
        if rig.delay:
            parts.append("one-sample delay")
    if rig.encoder_counts is not None:
        parts.append(f"{int(rig.encoder_counts)} counts/rev")
    if rig.noise_std is not None and rig.noise_std > 0:
        seed = f", seed {rig.noise_seed}" if rig.noise_seed is not None else ""
        parts.append(f"noise std {float(rig.noise_std):.3g} rad{seed}")
    return ", ".join(parts)


def torque_limit_lines(ax, u_max: float | None, **style: Any) -> list:
    """Draw the dashed lines u = +-``u_max`` (N m) on a torque panel, one legend entry
    :data:`TORQUE_LIMIT_LABEL`; nothing (``[]``) when ``u_max`` is ``None`` or infinite."""
    import math

    if u_max is None or not math.isfinite(float(u_max)):
        return []
    style = {"color": "0.35", "ls": "--", "lw": 0.9, **style}
    return [ax.axhline(float(u_max), label=TORQUE_LIMIT_LABEL, **style),
            ax.axhline(-float(u_max), label="_nolegend_", **style)]

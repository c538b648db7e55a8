"""Figures of maps: :func:`plot_map` (one controller) and :func:`plot_maps` (side by side), PNG, SVG or PDF."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from furuta_jax.model import paper
from furuta_jax.output.figure import label as axis_label, run_subtitle, save_figure
from furuta_jax.maps.spec import AXIS_NAMES, MapSpec
from furuta_jax.controllers.registry import controller_label
from furuta_jax.sim.simulation import STABILIZED, STATUS_NAMES

if TYPE_CHECKING:
    from furuta_jax.maps.compute import MapResult

__all__ = ["STATUS_COLORS", "plot_map", "plot_maps"]

STATUS_COLORS = ("#1b9e77", "#d95f02", "#7570b3", "#404040", "#e6ab02")
"""One colour per status of ``STATUS_NAMES``."""


def _plane_markers(spec: MapSpec):
    """[(label, x, y, in_plane)]: the paper's ICs projected on the map's axes."""
    ix, iy = AXIS_NAMES.index(spec.axes[0]), AXIS_NAMES.index(spec.axes[1])
    fixed = spec.to_json()["fixed"]
    out = []
    for key, label in (("IC1", "IC-(1)"), ("IC2", "IC-(2)")):
        ic = paper.INITIAL_CONDITIONS[key]
        in_plane = all(abs(ic[AXIS_NAMES.index(n)] - v) < 1e-12 for n, v in fixed.items())
        out.append((label, float(ic[ix]), float(ic[iy]), in_plane))
    return out


def _draw(ax, result: "MapResult", *, title: str | None = None, legend: bool = True):
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    spec = result.spec
    x, y = spec.axis_values()
    handles = []
    if spec.param_samples:
        mesh = ax.pcolormesh(x, y, result.fraction, shading="nearest", cmap="viridis", vmin=0.0, vmax=1.0)
        cbar = ax.figure.colorbar(mesh, ax=ax, fraction=0.046, pad=0.03)
        cbar.set_label(f"fraction of {spec.param_samples} plant draws stabilized (spread {spec.spread:g} %)")
    else:
        codes = result.grid(result.status).astype(float)
        cmap = ListedColormap(STATUS_COLORS)
        ax.pcolormesh(x, y, codes, shading="nearest", cmap=cmap, norm=BoundaryNorm(np.arange(-0.5, len(STATUS_NAMES)), cmap.N))
        n = codes.size
        for code, name in enumerate(STATUS_NAMES):
            count = int(np.sum(codes == code))
            handles.append(Patch(color=STATUS_COLORS[code], label=f"{name} ({100.0 * count / n:.1f} %)"))
        balanced = result.grid(result.balanced)
        if np.any(balanced != (codes == STABILIZED)) and balanced.any() and min(balanced.shape) >= 2:
            # Where the arm had not settled by the horizon but the pendulum was caught.
            from matplotlib.lines import Line2D

            ax.contour(x, y, balanced.astype(float), levels=[0.5], colors="white", linestyles="--", linewidths=1.3)
            handles.append(Line2D([], [], color="0.35", ls="--", lw=1.3,  # white on the map, grey in the legend
                                  label=f"pendulum balanced ({100.0 * float(np.mean(balanced)):.1f} %)"))
    for label, px, py, in_plane in _plane_markers(spec):
        inside = x[0] <= px <= x[-1] and y[0] <= py <= y[-1]
        if not inside:
            continue
        ax.plot(px, py, marker="*", ms=13, mfc="white" if in_plane else "none", mec="black", mew=1.2, ls="none")
        ax.annotate(label + ("" if in_plane else " (proj.)"), (px, py), xytext=(6, 6), textcoords="offset points",
                    fontsize=8, color="black", bbox=dict(boxstyle="round,pad=0.15", fc="white", alpha=0.75, lw=0))
    ax.set_xlabel(axis_label(spec.axes[0], suffix="(0)"))
    ax.set_ylabel(axis_label(spec.axes[1], suffix="(0)"))
    ax.set_title(title or controller_label(result.controller), fontsize=10)
    if legend and handles:  # outside the axes, right of them: it never covers the map
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=7,
                  frameon=False, title="status", title_fontsize=7)
    return handles


def _subtitle(spec: MapSpec) -> str:
    """Two lines: the run's settings (:func:`furuta_jax.output.figure.run_subtitle`: plant, torque limit,
    sample period, encoder, noise), then the map's own (horizon, solver, grid, fixed states)."""
    fixed = ", ".join(f"{n}(0) = {v:g}" for n, v in spec.to_json()["fixed"].items())
    nx, ny = spec.grid_shape
    return (run_subtitle(spec.rig, variations=bool(spec.variations), disturbance=bool(spec.disturbance)) + "\n"
            f"{spec.t_final:g} s horizon, {spec.solver} dt = {spec.dt:g} s, {nx} x {ny} grid, {fixed}")


def plot_map(result: "MapResult", path: str | os.PathLike, *, dpi: int | None = None) -> Path:
    """A labelled heatmap of one controller's map (statuses, or the stabilized fraction with draws).

    ``path``: .png, .svg or .pdf (the format); ``dpi``: dots per inch (default :data:`furuta_jax.output.figure.DEFAULT_DPI`)."""
    from furuta_jax.output.figure import subplots

    fig, ax = subplots(figsize=(7.2, 5.6))
    _draw(ax, result, title=f"{controller_label(result.controller)}: stability region")
    fig.suptitle(_subtitle(result.spec), fontsize=8, y=0.995)
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi)


def plot_maps(results: Sequence["MapResult"], path: str | os.PathLike, *, dpi: int | None = None) -> Path:
    """The controllers' maps side by side, one status legend (``path``, ``dpi``: as :func:`plot_map`)."""
    from furuta_jax.output.figure import subplots
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    k = len(results)
    fig, axes = subplots(1, k, figsize=(5.0 * k + 0.6, 4.9), squeeze=False, sharey=True)
    statuses, balanced = False, False
    for ax, r in zip(axes[0], results):
        handles = _draw(ax, r, legend=False,
                        title=f"{controller_label(r.controller)} ({100.0 * float(np.mean(r.status == STABILIZED)):.1f} % stabilized)")
        statuses |= any(isinstance(h, Patch) for h in handles)
        balanced |= any(isinstance(h, Line2D) for h in handles)
    for ax in axes[0][1:]:
        ax.set_ylabel("")
    legend = [Patch(color=c, label=name) for c, name in zip(STATUS_COLORS, STATUS_NAMES)] if statuses else []
    if balanced:
        legend.append(Line2D([], [], color="0.35", ls="--", lw=1.3, label="pendulum balanced at the horizon (arm anywhere)"))
    if legend:
        fig.legend(handles=legend, loc="lower center", ncol=len(legend), fontsize=8, frameon=False)
    fig.suptitle(_subtitle(results[0].spec), fontsize=9)
    fig.tight_layout(rect=(0, 0.06 if legend else 0, 1, 0.97))
    return save_figure(fig, path, dpi=dpi)


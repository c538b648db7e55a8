"""The figures of ``furuta-jax reproduce``: Figs. 3-6 of the paper from the batched runs, and the
same at the stated budget (:func:`figures`, :func:`budget_figures`)."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.atomic import temp_folder
from furuta_jax.model import paper
from furuta_jax.model.dynamics import dynamics
from furuta_jax.controllers.observer import lumped_disturbance, observer_estimates
from furuta_jax.controllers.registry import controller_label
from furuta_jax.reproduce.runs import IC_NAMES, _to_numpy, budget_rig, error_coordinates, initial_states
from furuta_jax.sim.simulation import simulate_batch

__all__ = ["figures", "budget_figures", "phase_results", "phase_stride", "PHASE_SAMPLES"]


@jax.jit
def _lumped_along(plant, disturbance, scale, A, B, t, z, u):
    def one(t, z, u):
        d = scale * disturbance(t)
        zdot = dynamics(plant, z, u) + jnp.stack([0.0 * d[0], d[0], 0.0 * d[0], d[1]])
        return lumped_disturbance(zdot, z, u, A, B)

    return jax.vmap(one)(t, z, u)


def _lumped(opts, traj, controller) -> np.ndarray:
    """True lumped disturbances [d1, d2] along a recorded trajectory, (n, 2)."""
    n = np.shape(traj.t)[0]
    padded = 1 << max(0, n - 1).bit_length()  # a few lengths, a few compiled programs
    t, z, u = (np.concatenate([a, np.repeat(a[-1:], padded - n, 0)]) for a in (traj.t, traj.z, traj.u))
    return np.asarray(_lumped_along(opts.plant(), opts.config().disturbance, 1.0 if opts.disturbance else 0.0,
                                    controller.A, controller.B, t, z, u))[:n]


PHASE_SAMPLES = 200_000
"""Most samples per trajectory of the phase portraits (fig6): every step up to this, else every k-th."""


def phase_stride(n_steps: int) -> int:
    """Steps between the phase portraits' samples: 1, or the least that keeps them within PHASE_SAMPLES."""
    return max(1, -(-n_steps // PHASE_SAMPLES))


def phase_results(opts, names) -> dict[str, Any]:
    """``names`` on IC-(1), IC-(2) recorded at (nearly) every step of their own solver, for the phase portraits."""
    controllers, out = opts.controllers(), {}
    for name in names:
        dt = opts.config(name=name).dt
        stride = phase_stride(opts.config(name=name).n_steps)
        config = dataclasses.replace(opts, record_dt=stride * dt).config(record=True, name=name)
        out[name] = simulate_batch(controllers[name], opts.plant(), initial_states(), config,
                                   disturbance_scale=np.full(2, float(opts.disturbance)))
    return out


def figures(out: Path, opts, results, rows, figure=None, phase=None, rig=None) -> list[str]:
    """fig3-6 in ``figure.format`` (:class:`furuta_jax.output.figure.FigureOptions`); returns the file names.
    ``phase``: the results the phase portraits (fig6) are drawn from (default: NDO-SMC and coupled SMC
    rerun and recorded at (nearly) every step). ``rig``: the rig the runs had (default ``opts.rig``),
    named in every figure's subtitle (:func:`furuta_jax.output.figure.run_subtitle`); its torque limit is drawn
    on the torque panels."""
    from furuta_jax.output.figure import FigureOptions, label, run_subtitle, save_figure, subplots, symbol, torque_limit_lines

    figure = figure or FigureOptions()
    rig = opts.rig if rig is None else rig
    subtitle = run_subtitle(rig, variations=opts.variations, disturbance=opts.disturbance)
    status = {(r["controller"], r["ic"]): r for r in rows}
    written = []

    def save(fig, stem):
        path = save_figure(fig, figure.path(out, stem), dpi=figure.dpi)
        written.append(path.name)

    def traj(name, i, source=results):
        tr = _to_numpy(source[name].trajectory)
        tr = jax.tree_util.tree_map(lambda a: a[i], tr)
        t_event = status[(name, IC_NAMES[i])]["t_event"]
        keep = tr.t <= (t_event if t_event is not None else np.inf)
        return jax.tree_util.tree_map(lambda a: a[keep], tr), t_event

    styles = {"ndo_smc": dict(color="C0", lw=1.4), "coupled_smc": dict(color="C3", lw=0.9, alpha=0.85)}
    for i, (stem, ic) in enumerate((("fig3_ic1", "IC1"), ("fig4_ic2", "IC2"))):
        fig, axes = subplots(4, 1, figsize=(8, 9), sharex=True)
        for name, style in styles.items():
            tr, t_event = traj(name, i)
            legend = f"{controller_label(name)} ({status[(name, ic)]['status']})"
            for ax, y in zip(axes, (tr.z[:, 0], tr.z[:, 2], tr.u, tr.sigma)):
                ax.plot(tr.t, y, label=legend, **style)
            if t_event is not None:
                for ax in axes:
                    ax.axvline(t_event, color=style["color"], ls=":", lw=1)
        for ax, name in zip(axes, ("phi1", "phi2", "u", "sigma")):
            ax.set_ylabel(label(name))
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel(label("t"))
        axes[0].legend(loc="upper right", fontsize=8)
        limits = torque_limit_lines(axes[2], rig.u_max)
        if limits:
            axes[2].legend(handles=limits[:1], loc="upper right", fontsize=7)
        z0 = paper.INITIAL_CONDITIONS[ic]
        fig.suptitle(f"{ic}: $z(0)$ = [{z0[0]:.3g}, {z0[1]:.3g}, {z0[2]:.3g}, {z0[3]:.3g}]\n{subtitle}", fontsize=10)
        fig.subplots_adjust(left=0.11, right=0.98, bottom=0.06, top=0.935, hspace=0.12)
        save(fig, stem)

    ctrl = opts.controllers()["ndo_smc"]
    fig, axes = subplots(2, 4, figsize=(14, 6), sharex=True)
    for i, ic in enumerate(IC_NAMES):
        tr, _ = traj("ndo_smc", i)
        d = _lumped(opts, tr, ctrl)
        est = observer_estimates(tr.xc, tr.z)
        panels = [(tr.z[:, 1], est[:, 0], "phi1dot"), (tr.z[:, 3], est[:, 2], "phi2dot"),
                  (d[:, 0], tr.xc[:, 1], "d1"), (d[:, 1], tr.xc[:, 3], "d2")]
        for ax, (true, estimate, name) in zip(axes[i], panels):
            sym = symbol(name)[1:-1]
            ax.plot(tr.t, true, color="k", lw=1.2, label=symbol(name))
            ax.plot(tr.t, estimate, color="C1", lw=1.0, ls="--", label=f"estimate $\\hat{{{sym}}}$")
            ax.set_title(f"{ic}: {label(name)}", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel(label("t"))
    fig.suptitle(f"NDO-SMC: states and observer estimates (gain assignment {opts.assignment})\n{subtitle}", fontsize=10)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.09, top=0.88, wspace=0.28, hspace=0.3)
    save(fig, "fig5_estimates")

    fine = phase if phase is not None else phase_results(opts, tuple(styles))
    fig, axes = subplots(2, 2, figsize=(10, 8))
    for i, ic in enumerate(IC_NAMES):
        for name, style in styles.items():
            tr, _ = traj(name, i, fine)
            for j, (a, b, xl, yl) in enumerate(((0, 1, "phi1", "phi1dot"), (2, 3, "phi2", "phi2dot"))):
                ax = axes[i, j]
                ax.plot(tr.z[:, a], tr.z[:, b], label=controller_label(name), **style)
                ax.plot(tr.z[0, a], tr.z[0, b], "o", color=style["color"])
                ax.set_xlabel(label(xl))
                ax.set_ylabel(label(yl))
                ax.set_title(f"{ic}: {'arm' if j == 0 else 'pendulum'} phase portrait", fontsize=10)
                ax.grid(alpha=0.3)
        axes[i, 0].legend(fontsize=8)
    every = float(fine["ndo_smc"].trajectory.t[0, 1] - fine["ndo_smc"].trajectory.t[0, 0])
    fig.suptitle(f"phase portraits, NDO-SMC sampled every {every:.3g} s\n{subtitle}", fontsize=10)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.07, top=0.9, wspace=0.25, hspace=0.3)
    save(fig, "fig6_phase")
    return written


def budget_figures(out: Path, opts, results, rows, figure=None, suffix: str = "_budget") -> list[str]:
    """Figs. 3-6 of the budget runs, as ``fig3_ic1{suffix}.png`` and so on (the phase portraits from the
    budget runs' own recorded samples; the subtitles and torque limits those of the budget's rig)."""
    results = {**results, "ndo_smc": error_coordinates(results["ndo_smc"])}
    with temp_folder(out, "figures") as tmp:
        names = figures(Path(tmp), opts, results, rows, figure, phase=results, rig=budget_rig(opts.rig))
        moved = []
        for name in names:
            target = f"{Path(name).stem}{suffix}{Path(name).suffix}"
            shutil.move(str(Path(tmp) / name), str(out / target))
            moved.append(target)
    return moved

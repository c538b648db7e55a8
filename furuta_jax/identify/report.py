"""The outputs of a fit: ``plant.json`` (a ``--plant`` file), ``report.md`` and a figure per run."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from furuta_jax.identify.data import Run
from furuta_jax.identify.shooting import SEPARATION, Fit
from furuta_jax.identify.model import COMBINATIONS, FRICTION, LABELS, UNITS
from furuta_jax.output.figure import FigureOptions, label, save_figure, subplots
from furuta_jax.output.io import write_json, write_text
from furuta_jax.output.markdown import table
from furuta_jax.rig.plant_file import plant_file_object

__all__ = ["plant_object", "write_outputs", "CONVENTION"]

CONVENTION = ("fields from the combinations with g known: m2 l2 = e / g, l2 = d / (m2 l2), m2 = (m2 l2) / l2, "
              "l1 = b / (m2 l2), J1 = a - b^2 / d, J2 = c - d; where the data do not fix d = m2 l2^2, a weak prior "
              "at the uniform rod's J2 = m2 l2^2 / 3 does")


def plant_object(result: Fit, *, preset: str | None = None, data: Sequence[str] = ()) -> dict:
    """The ``plant.json`` object of a fit: fitted fields and friction (what ``--plant`` reads), their standard
    errors, the combinations with theirs, and how the fields follow from the combinations."""
    combos = {n: {"name": LABELS[n], "value": result.kappa[n], "standard_error": result.se[n], "unit": UNITS[n]}
              for n in COMBINATIONS}
    return plant_file_object(result.params, {n: result.kappa[n] for n in FRICTION}, preset=preset,
                             standard_error={"params": dict(result.params_se), "friction": {n: result.se[n] for n in FRICTION}},
                             combinations=combos, convention=CONVENTION, d_from_data=result.d_from_data,
                             units={**{n: UNITS[n] for n in ("m2", "l1", "l2", "J1", "J2")}, "g": "m/s^2",
                                    **{n: UNITS[n] for n in FRICTION}, "eps": "rad/s"},
                             data=[str(d) for d in data])


def _fmt(v: float) -> str:
    return f"{v:.5g}"


def _separation_lines(result: Fit) -> list[str]:
    if not result.separation:
        return [f"Every direction of (log a, ..., log e, friction) is fixed by the data to within "
                f"{SEPARATION:.0%} relative standard error: the data separate all nine."]
    lines = [f"Directions of (log a, ..., log e, friction / its scale) that the data alone fix only to worse than "
             f"{SEPARATION:.0%} (relative standard error; weights normalised to the largest):", ""]
    for err, weights in result.separation:
        combo = " + ".join(f"{w:g} {LABELS[n]}" for n, w in weights.items())
        lines.append(f"- {combo}: {err:.3g}")
    return lines


def report_text(result: Fit, runs: Sequence[Run], predictions: Sequence[tuple], *, figures: Sequence[str],
                command: str | None = None, seconds: float | None = None, checks: Sequence[tuple] = ()) -> str:
    """``report.md``: the fit per file, the combinations and fields with standard errors, what is not separated;
    ``checks``: (run, prediction, figure name) of held-out runs (predicted, not fitted)."""
    out = ["# Plant identification", ""]
    if command:
        out += [f"Command: `{command}`", ""]
    out += [f"{len(runs)} run(s), {result.n_residuals} residuals, segments of {result.segment_samples} samples; "
            f"best of {len(result.costs)} start(s) after {result.steps} Levenberg-Marquardt steps "
            f"(final costs: {', '.join(_fmt(c) for c in result.costs)})"
            + (f"; {seconds:.1f} s." if seconds is not None else "."), "",
            "## Fit per file", "",
            "Normalised RMS error: RMS of (predicted - measured) over the RMS of the measured angle about its mean. "
            "Segments: each segment simulated from its fitted initial state; free run: the whole record simulated "
            "from the initial state fitted on its first segment.", ""]
    rows = []
    for run, nrms, (_, free), fig, sigma in zip(runs, result.nrms, predictions, figures, result.sigma):
        rows.append([os.path.basename(run.name), len(run.t), _fmt(run.dt), f"{nrms[0]:.2%}", f"{nrms[1]:.2%}",
                     f"{free[0]:.2%}", f"{free[1]:.2%}", f"{sigma[0]:.3g}, {sigma[1]:.3g}", fig])
    for run, (_, free), fig in checks:
        rows.append([os.path.basename(run.name) + " (held out)", len(run.t), _fmt(run.dt), "-", "-", f"{free[0]:.2%}",
                     f"{free[1]:.2%}", "-", fig])
    out += [table(["file", "samples", "Ts (s)", "phi1 segments", "phi2 segments", "phi1 free run", "phi2 free run",
                   "noise phi1, phi2 (rad)", "figure"], rows), ""]
    out += ["## Combinations", "", table(["quantity", "value", "standard error", "unit"],
                                         [[LABELS[n], _fmt(result.kappa[n]), _fmt(result.se[n]), UNITS[n]]
                                          for n in COMBINATIONS]), ""]
    out += ["## Fields and friction (plant.json)", "", f"Convention: {CONVENTION}. "
            + ("The data fix d = m2 l2^2." if result.d_from_data else
               "The data do not fix d = m2 l2^2 (the pendulum swung too little): m2, l2, J1, J2 rest on the convention; "
               "a, b, c, e do not."), "",
            table(["field", "value", "standard error", "unit"],
                  [[n, _fmt(result.params[n]), _fmt(result.params_se[n]), UNITS[n]] for n in ("m2", "l1", "l2", "J1", "J2")]
                  + [[LABELS[n], _fmt(result.kappa[n]), _fmt(result.se[n]), UNITS[n]] for n in FRICTION]), "",
            "## What the data cannot separate", ""] + _separation_lines(result) + [""]
    return "\n".join(out)


def figure_of_run(run: Run, result: Fit, index: int | None, prediction: np.ndarray, path: Path, dpi: int | None) -> Path:
    """Measured angles of a run against the fitted segments (``index`` of the run in the fit; ``None``: a
    held-out run, no segments) and the free run, with their differences."""
    fig, axes = subplots(2, 2, figsize=(11, 6), sharex=True)
    starts, states = result.segments[index] if index is not None else ((), ())
    L = result.segment_samples
    for col, (name, j, y) in enumerate((("phi1", 0, run.phi1), ("phi2", 2, run.phi2))):
        ax, err_ax = axes[0, col], axes[1, col]
        ax.plot(run.t, y, color="0.5", lw=2.5, label="measured")
        for k, (s, z) in enumerate(zip(starts, states)):
            ax.plot(run.t[s:s + L], z[:, j], color="C0", lw=1, label="fitted segments" if k == 0 else None)
            err_ax.plot(run.t[s:s + L], z[:, j] - y[s:s + L], color="C0", lw=1, label="segments" if k == 0 else None)
        ax.plot(run.t, prediction[:, j], color="C1", lw=1, ls="--", label="free run")
        err_ax.plot(run.t, prediction[:, j] - y, color="C1", lw=1, ls="--", label="free run")
        ax.set_ylabel(label(name))
        err_ax.set_ylabel(f"predicted - measured {label(name, description=False)}")
        err_ax.set_xlabel(label("t"))
        ax.legend(fontsize=8)
        err_ax.legend(fontsize=8)
    held = "" if index is not None else " (held out)"
    fig.suptitle(f"{os.path.basename(run.name)}{held}: measured against the identified plant", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi)


def write_outputs(out: str | os.PathLike, result: Fit, runs: Sequence[Run], predictions: Sequence[tuple], *,
                  preset: str | None = None, figure: FigureOptions | None = None, command: str | None = None,
                  seconds: float | None = None, checks: Sequence[tuple] = ()) -> dict[str, Path]:
    """Write ``plant.json``, ``report.md`` and ``fit_<file stem>.<format>`` per run into ``out`` (``checks``:
    (run, prediction) of held-out runs, ``check_<file stem>.<format>``); the paths by name."""
    figure = figure or FigureOptions()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names, paths = [], {}
    for i, (run, (states, _)) in enumerate(zip(runs, predictions)):
        stem = f"fit_{i + 1}_{Path(run.name).stem}" if len(runs) > 1 else f"fit_{Path(run.name).stem}"
        p = figure_of_run(run, result, i, states, figure.path(out, stem), figure.dpi)
        names.append(p.name)
        paths[p.name] = p
    check_rows = []
    for i, (run, prediction) in enumerate(checks):
        stem = f"check_{i + 1}_{Path(run.name).stem}" if len(checks) > 1 else f"check_{Path(run.name).stem}"
        p = figure_of_run(run, result, None, prediction[0], figure.path(out, stem), figure.dpi)
        paths[p.name] = p
        check_rows.append((run, prediction, p.name))
    paths["plant.json"] = write_json(out / "plant.json", plant_object(result, preset=preset, data=[r.name for r in runs]))
    paths["report.md"] = write_text(out / "report.md", report_text(result, runs, predictions, figures=names, command=command,
                                                                   seconds=seconds, checks=check_rows))
    return paths

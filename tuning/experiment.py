"""Shared driver of the tuning experiments in ``experiments/`` (one command each).

:data:`COMMON` holds the settings the three experiments share (cases, seeds, horizon,
solver, optimiser); :func:`experiment_settings` adds an experiment's own ones.
``run_experiment(name, settings, argv)`` runs :func:`furuta_jax.tuning.loop.tune` into
``out/tune/<variant>/`` (all run files: log, checkpoint, ...) and copies ``tuned.json``,
``comparison.md`` and ``loss.png`` to ``experiments/results/<variant>_tuned.json``,
``<variant>_comparison.md`` and ``<variant>_loss.png``. The variant is the experiment's
name, plus ``_umax<U>`` with ``--u-max U`` (the actuator saturated at U N m inside the
loop, the held-out set and the baselines evaluated at the same budget, the effort weight
on: ``--effort``, default :data:`BUDGET_EFFORT`; the failure penalty :data:`BUDGET_PENALTY`).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = ["run_experiment", "experiment_settings", "variant_name", "budget_overrides", "COMMON", "BUDGET_EFFORT", "BUDGET_PENALTY",
           "RESULTS"]

RESULTS = Path(__file__).resolve().parent.parent / "experiments" / "results"
COMMON: dict[str, Any] = {
    "optimizer": "adam",
    "learning_rate": 0.05,
    "steps": 40,
    "checkpoint_every": 5,
    "train_cases": 12,
    "heldout_cases": 16,
    "hard_train_cases": 6,
    "hard_heldout_cases": 8,
    "train_seed": 0,
    "heldout_seed": 1,
    "t_final": 20.0,
    "dt": 1e-3,
    "solver": "lawson_rk4",
    "map_grid": 16,
    "reference_check": True,
    "space": "gains",  # the coordinates the committed results were tuned in
}
"""Settings shared by the tuning experiments (``tuning.TuneConfig`` keys)."""
BUDGET_EFFORT = 1.0
"""Effort weight (per N^2 m^2 s of int u^2 dt, against ITSE in rad^2 s^2) of a budgeted (``--u-max``) run."""
BUDGET_PENALTY = 300.0
"""Failure penalty of a budgeted run (units of J). At 2 N m about half the training cases (all the hard ones
around IC-(2)) fail for every gain set tried, and the default 1e4 makes their penalty drown the ITSE of the
stabilized ones (measured: a fixed-K run moved the loss by 0.1 % and raised the held-out ITSE by 6 %); 300
still exceeds every stabilized J seen at this budget (<= 170), and a fallen pendulum costs ~8x it."""


def experiment_settings(**own) -> dict[str, Any]:
    """:data:`COMMON` with an experiment's own settings (``tune``, ``K``, ...) on top."""
    return {**COMMON, **own}


def variant_name(name: str, u_max: float | None) -> str:
    """``name``, or ``name_umax<U>`` for a run at the torque budget U (N m): ``tune_fixed_K_umax2``."""
    return name if u_max is None else f"{name}_umax{u_max:g}".replace(".", "p")


def budget_overrides(settings: Mapping[str, Any], u_max: float | None, effort: float | None,
                     budget: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Settings with the torque budget ``u_max`` (N m), the effort weight (when a budget is set and
    ``effort`` is None: the ``budget`` settings' own, else ``BUDGET_EFFORT``) and, with a budget, the penalty :data:`BUDGET_PENALTY` unless set and
    the experiment's own ``budget`` settings on top (its cases at the limit, ...; ignored without one)."""
    out = dict(settings)
    if u_max is not None:
        out.update(budget or {})
        out["u_max"] = float(u_max)
        out.setdefault("penalty", BUDGET_PENALTY)
    if effort is None and u_max is not None:  # the experiment's own budget weight, else the common one
        effort = dict(out.get("weights", {})).get("effort", BUDGET_EFFORT)
    if effort is not None:
        out["weights"] = {**dict(out.get("weights", {})), "effort": float(effort)}
    return out


def _parser(name: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m experiments.{name}", description=f"tuning experiment {name}")
    p.add_argument("--out", help="run folder (default: out/tune/<variant>)")
    p.add_argument("--steps", type=int, help="override the number of optimiser steps")
    p.add_argument("--u-max", type=float, metavar="N_M",
                   help="actuator torque limit inside the loop, in N m (> 0); results go to <name>_umax<U>_*")
    p.add_argument("--effort", type=float, metavar="W",
                   help=f"effort weight on int u^2 dt (N^2 m^2 s), >= 0 (default: 0; {BUDGET_EFFORT:g} with --u-max)")
    p.add_argument("--map-grid", type=int, metavar="N", help="points per axis of the comparison map (0: none)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress line or compile notice on stderr")
    p.add_argument("--results", default=str(RESULTS), help="where to copy tuned.json, comparison.md, loss.png")
    return p


def run_experiment(name: str, settings: Mapping[str, Any], argv: Sequence[str] | None = None,
                   budget: Mapping[str, Any] | None = None, runs_as: str | None = None) -> int:
    """Run one experiment; ``argv`` may override ``--steps``, ``--out`` and add ``--resume``/``--no-progress``;
    ``budget``: settings that replace those of ``settings`` in a run with ``--u-max`` (:func:`budget_overrides`);
    ``runs_as``: the command that starts it, as the result files record it (default
    ``python -m experiments.<name>``), for an experiment module that runs several named variants.

    Turns on float64 (``jax_enable_x64``) as the CLI does (without it the run would be float32), and one JAX
    CPU device per core as well: a search's candidates are split over them (:mod:`tuning.batch_value`)."""
    import jax

    from furuta_jax._internal.devices import use_every_core

    jax.config.update("jax_enable_x64", True)
    use_every_core()
    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.loop import tune

    args = _parser(name).parse_args(argv)
    variant = variant_name(name, args.u_max)
    out = args.out or f"out/tune/{variant}"
    try:
        data = budget_overrides(settings, args.u_max, args.effort, budget)
        for key in ("steps", "map_grid"):
            if getattr(args, key) is not None:
                data[key] = getattr(args, key)
        cfg = TuneConfig.from_stored(data, where=name)  # committed settings without "search" were run with adam
        flags = [f"--{k.replace('_', '-')} {getattr(args, k):g}" for k in ("steps", "u_max", "effort", "map_grid")
                 if getattr(args, k) is not None]
        command = " ".join([runs_as or f"python -m experiments.{name}", *flags])
        log = lambda m: print(m, file=sys.stderr)  # noqa: E731
        result = tune(cfg, out, resume=args.resume, progress=not args.no_progress, log=log, command=command)
    except ValueError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return 2
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    for src in ("tuned.json", "comparison.md", "loss.png"):
        shutil.copyfile(result.out_dir / src, results / f"{variant}_{src}")
    print(f"{name}: results in {results}/{variant}_*", file=sys.stderr)
    return 0

"""``furuta-jax tune``: :func:`run_from_args`, and the tuning names at their historical place.

The pieces live in :mod:`tuning.config` (:class:`TuneConfig`, settings files, flags),
:mod:`tuning.checkpoint` (``checkpoint.json``) and :mod:`tuning.loop` (:func:`tune`, the
optax loop and the files it writes); they are re-exported here so that
``from tuning.optimize import ...`` keeps working.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from furuta_jax.tuning.config import OPTIMIZERS, SCHEDULES, WEIGHT_NAMES, TuneConfig, config_from_args, load_config, parse_weights
from furuta_jax.tuning.loop import TuneResult, build_problem, guard_rejects, make_optimizer, tune
from furuta_jax.tuning.objective import GRAD_MODES

__all__ = ["TuneConfig", "OPTIMIZERS", "SCHEDULES", "GRAD_MODES", "WEIGHT_NAMES", "load_config", "make_optimizer",
           "guard_rejects", "build_problem", "tune", "TuneResult", "parse_weights", "config_from_args", "run_from_args"]


def run_from_args(args, log: Callable[[str], None]) -> TuneResult:
    """``furuta-jax tune``: build the configuration from ``args`` and run :func:`tune`."""
    cfg = config_from_args(args)
    command = "furuta-jax tune " + " ".join(args.argv) if getattr(args, "argv", None) else None
    result = tune(cfg, args.out, resume=args.resume, progress=not args.no_progress, log=log, command=command)
    log(f"wrote {Path(args.out) / 'tuned.json'}, comparison.md, loss.png")
    return result

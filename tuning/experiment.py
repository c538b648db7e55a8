"""Shared driver of the three tuning experiments in ``experiments/`` (one command each).

``run_experiment(name, settings, argv)`` runs :func:`tuning.optimize.tune` with the
experiment's settings into ``out/tune/<name>/`` (all run files: log, checkpoint, ...)
and copies ``tuned.json``, ``comparison.md`` and ``loss.png`` to
``experiments/results/<name>_tuned.json``, ``<name>_comparison.md`` and ``<name>_loss.png``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = ["run_experiment", "RESULTS"]

RESULTS = Path(__file__).resolve().parent.parent / "experiments" / "results"


def run_experiment(name: str, settings: Mapping[str, Any], argv: Sequence[str] | None = None) -> int:
    """Run one experiment; ``argv`` may override ``--steps``, ``--out`` and add ``--resume``/``--no-progress``.

    Turns on float64 (``jax_enable_x64``) as the CLI does: without it the run would be float32."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from tuning.optimize import TuneConfig, tune

    parser = argparse.ArgumentParser(prog=f"experiments/{name}.py", description=f"tuning experiment {name}")
    parser.add_argument("--out", default=f"out/tune/{name}", help="run folder (default: out/tune/<name>)")
    parser.add_argument("--steps", type=int, help="override the number of optimiser steps")
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run from its checkpoint")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--results", default=str(RESULTS), help="where to copy tuned.json, comparison.md, loss.png")
    args = parser.parse_args(argv)
    try:
        cfg = TuneConfig.from_dict(dict(settings), where=name)
        if args.steps is not None:
            cfg = cfg.replace(steps=args.steps)
        command = f"python experiments/{name}.py" + (f" --steps {args.steps}" if args.steps is not None else "")
        log = lambda m: print(m, file=sys.stderr)  # noqa: E731
        result = tune(cfg, args.out, resume=args.resume, progress=not args.no_progress, log=log, command=command)
    except ValueError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return 2
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    for src, dst in (("tuned.json", f"{name}_tuned.json"), ("comparison.md", f"{name}_comparison.md"), ("loss.png", f"{name}_loss.png")):
        shutil.copyfile(result.out_dir / src, results / dst)
    print(f"{name}: results in {results}/{name}_*", file=sys.stderr)
    return 0

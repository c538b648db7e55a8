"""Benchmark: the cost of the 2 N m tuning experiment's classification and of its CMA-ES generations.

    .venv/bin/python -m benchmarks.tune_generations                      # this checkout, 20 generations
    .venv/bin/python -m benchmarks.tune_generations --tree OLD --label before --devices 1

Runs ``experiments.tune_global --u-max 2``'s settings (its ``BUDGET``) in a fresh process per tree:
the training cases' classification, then ``--generations`` CMA-ES generations from the paper's gains
(the search's own code: its value program, the step-size rule, evosax), and records per run the
process CPU seconds and the wall seconds of the classification, of the first generation (its
compiles) and the median of the others, the CPU nanoseconds per trajectory-step of those, the best
loss after each generation (two trees should agree to rounding) and the load average before and
after (a shared machine: the timings are upper bounds). ``--tree`` is a source tree of this project
(``git archive REV | tar -x -C DIR``; unless it is this checkout, its ``tuning/`` is linked as
``furuta_jax/tuning`` when it has none); ``--dt`` sets the step of both trees where their experiments differ. Appends the runs to
``benchmarks/results_tune.json`` (``--out``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results_tune.json"

_CHILD = r"""
import json, os, sys, time
import jax
jax.config.update("jax_enable_x64", True)
devices = int(sys.argv[2])
if devices:
    jax.config.update("jax_num_cpu_devices", devices)
import numpy as np
from experiments.tune_global import SETTINGS, BUDGET
from furuta_jax.tuning.experiment import budget_overrides
from furuta_jax.tuning.config import TuneConfig
from furuta_jax.tuning.budget import classify_training
from furuta_jax.tuning.loop import build_problem
from furuta_jax.tuning.parametrization import to_unconstrained
from furuta_jax.tuning.steprule import step_rule
from furuta_jax.tuning import search as S

generations = int(sys.argv[1])
settings = budget_overrides(SETTINGS, 2.0, None, BUDGET)
if sys.argv[3]:
    settings["dt"] = float(sys.argv[3])
cfg = TuneConfig.from_stored(settings, where="benchmark")
clock = lambda: (time.perf_counter(), time.process_time())
load0 = os.getloadavg()
param = cfg.parametrization()
train, _ = cfg.case_sets()
theta0 = np.asarray(to_unconstrained(cfg.start_values(), param))
w0, c0 = clock()
train, _ = classify_training(cfg, train, param, theta0)
w1, c1 = clock()
problem = build_problem(cfg, train)
try:
    value, _ = S.batched(problem, param, cfg.grad_mode, calls=cfg.steps + 1)
except TypeError:  # code before the value program took the number of calls
    value, _ = S.batched(problem, param, cfg.grad_mode)
rule = step_rule(cfg, param, problem.base, train)
marks = []
found = S.cmaes(value, theta0, sigma=cfg.sigma, population=cfg.starts, generations=generations - 1, seed=cfg.train_seed,
                rollouts_per_eval=len(train), rule=rule, on_step=lambda rec: marks.append(clock()))
walls = np.diff([w1] + [m[0] for m in marks]); cpus = np.diff([c1] + [m[1] for m in marks])
traj_steps = cfg.starts * len(train) * problem.config.n_steps
print(json.dumps({"devices": len(jax.devices()), "cases": len(train), "population": cfg.starts, "dt": problem.config.dt,
                  "classify_wall_s": round(w1 - w0, 2), "classify_cpu_s": round(c1 - c0, 2),
                  "first_generation_wall_s": round(float(walls[0]), 2), "first_generation_cpu_s": round(float(cpus[0]), 2),
                  "generation_wall_s": round(float(np.median(walls[1:])), 3), "generation_cpu_s": round(float(np.median(cpus[1:])), 3),
                  "ns_per_trajectory_step_cpu": round(float(np.median(cpus[1:])) / traj_steps * 1e9, 1),
                  "best_loss": [h["best_loss"] for h in found["history"]],
                  "load_average_before": [round(x, 2) for x in load0],
                  "load_average_after": [round(x, 2) for x in os.getloadavg()]}))
"""


def run_tree(tree: Path, generations: int, devices: int, dt: float | None = None) -> dict:
    """One fresh process on ``tree`` (its record, see the module); ``dt`` (s) replaces the experiment's."""
    tree = tree.resolve()
    link = tree / "furuta_jax" / "tuning"
    # another tree's tuning/ would otherwise be this checkout's (the editable install maps the package here)
    if tree != ROOT and not link.exists() and (tree / "tuning").is_dir():
        link.symlink_to(tree / "tuning")
    env = {**os.environ, "PYTHONPATH": str(tree), "JAX_PLATFORMS": "cpu"}
    env.pop("JAX_NUM_CPU_DEVICES", None)
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(generations), str(devices), "" if dt is None else repr(dt)],
                          cwd=tree, env=env,
                          capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"benchmark run on {tree} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tree", default=str(ROOT), help="source tree to run (default: this checkout)")
    ap.add_argument("--label", default="this code", help="name of the run in the results")
    ap.add_argument("--generations", type=int, default=20, help="CMA-ES generations (>= 2)")
    ap.add_argument("--devices", type=int, default=0, help="JAX CPU devices (0: JAX's default, one)")
    ap.add_argument("--dt", type=float, help="time step (s) instead of the experiment's (to compare trees whose experiments differ)")
    ap.add_argument("--out", default=str(OUT), help="JSON file the run is appended to")
    args = ap.parse_args(argv)
    if args.generations < 2 or args.devices < 0:
        print("tune_generations: error: --generations must be >= 2 and --devices >= 0", file=sys.stderr)
        return 2
    record = {"label": args.label, **run_tree(Path(args.tree), args.generations, args.devices, args.dt)}
    out = Path(args.out)
    runs = json.loads(out.read_text())["runs"] if out.exists() else []
    from furuta_jax.output.io import write_json

    write_json(out, {"command": "python -m benchmarks.tune_generations", "runs": runs + [record]})
    print(json.dumps({k: v for k, v in record.items() if k != "best_loss"}), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

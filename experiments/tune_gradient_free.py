"""Does the gradient pay? Adam on the differentiable objective against scipy's gradient-free
Nelder-Mead and Powell on the same objective, with the same wall-time budget, for the 7 gains
(K fixed to the printed K) and for the 11 (K tuned too, from K_LQR).

    .venv/bin/python -m experiments.tune_gradient_free [--budget 90] [--train-cases 8]   # needs scipy (the test extra)

Every method starts from the same point and minimises the same objective (``tuning.objective``:
mean penalised ITSE over the training cases, the settings below); a gradient-free evaluation
costs one batch of rollouts, an Adam step one batch forward and backward. Each method's best
loss so far is recorded against wall time (compilation excluded: both objectives are compiled
before the clock starts) and against rollouts (simulations of one case). Writes
experiments/results/tune_gradient_free.json and docs/img/tune_gradient_free.png.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SETUPS = {"7 gains (K printed)": {"tune": ["ndo_smc"], "K": "printed"},
          "11 gains (K from K_LQR)": {"tune": ["ndo_smc", "K"], "K": "lqr"}}


def _problem(settings):
    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.loop import build_problem
    from furuta_jax.tuning.parametrization import to_unconstrained

    cfg = TuneConfig.from_dict(settings)
    train, _ = cfg.case_sets()
    param = cfg.parametrization()
    return cfg, build_problem(cfg, train), param, np.asarray(to_unconstrained(cfg.start_values(), param)), len(train)


def run_adam(cfg, problem, param, theta0, n_cases, budget):
    """Adam with the loop's optimiser (no guard), best loss vs (seconds, rollouts)."""
    import optax

    from furuta_jax.tuning.loop import make_optimizer
    from furuta_jax.tuning.objective import value_and_grad

    opt = make_optimizer(cfg)
    theta, state = jax.numpy.asarray(theta0), opt.init(jax.numpy.asarray(theta0))
    trace, best, t0, rollouts = [], np.inf, time.perf_counter(), 0
    while time.perf_counter() - t0 < budget:
        (loss, _), grad = value_and_grad(theta, problem, param)
        rollouts += n_cases
        best = min(best, float(loss))
        trace.append((time.perf_counter() - t0, rollouts, best))
        updates, state = opt.update(jax.numpy.where(jax.numpy.isfinite(grad), grad, 0.0), state, theta)
        theta = optax.apply_updates(theta, updates)
    return trace


def run_scipy(method, problem, param, theta0, n_cases, budget):
    """scipy.optimize.minimize(method) on the value only, stopped at the wall-time budget."""
    from scipy.optimize import minimize

    from furuta_jax.tuning.objective import objective_value

    trace, state = [], {"best": np.inf, "rollouts": 0}
    t0 = time.perf_counter()

    class Budget(Exception):
        pass

    def f(theta):
        if time.perf_counter() - t0 >= budget:
            raise Budget
        loss = float(objective_value(theta, problem, param)[0])
        state["rollouts"] += n_cases
        state["best"] = min(state["best"], loss)
        trace.append((time.perf_counter() - t0, state["rollouts"], state["best"]))
        return loss

    options = {"maxiter": 10**6, "maxfev": 10**6, "xatol": 1e-8, "fatol": 1e-10} if method == "Nelder-Mead" else \
              {"maxiter": 10**6, "maxfev": 10**6, "xtol": 1e-8, "ftol": 1e-10}
    try:
        minimize(f, theta0, method=method, options=options)
    except Budget:
        pass
    return trace


def main(argv=None) -> int:
    jax.config.update("jax_enable_x64", True)
    p = argparse.ArgumentParser(prog="experiments/tune_gradient_free.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--budget", type=float, default=90.0, help="wall-time budget per method and setup (s, default 90)")
    p.add_argument("--train-cases", type=int, default=8, help="training cases (IC-(1), IC-(2) + random; default 8)")
    p.add_argument("--t-final", type=float, default=20.0, help="horizon (s, default 20)")
    p.add_argument("--out", default=str(ROOT / "experiments" / "results" / "tune_gradient_free.json"))
    p.add_argument("--plot", default=str(ROOT / "docs" / "img" / "tune_gradient_free.png"))
    args = p.parse_args(argv)
    from furuta_jax.tuning.objective import objective_value, value_and_grad

    common = {"train_cases": args.train_cases, "heldout_cases": 1, "t_final": args.t_final, "dt": 1e-3,
              "solver": "lawson_rk4", "learning_rate": 0.05, "steps": 10**4, "space": "gains"}
    results = {"config": {**common, "budget_s": args.budget, "steps": None,
                          "note": "best training loss so far; compilation excluded; rollouts = simulated cases"},
               "runs": {}}
    for label, own in SETUPS.items():
        cfg, problem, param, theta0, n = _problem({**common, **own})
        t = time.perf_counter()
        value_and_grad(theta0, problem, param)[0][0].block_until_ready()  # compile both before any clock
        objective_value(theta0, problem, param)[0].block_until_ready()
        print(f"{label}: compiled in {time.perf_counter() - t:.0f} s", file=sys.stderr)
        runs = {"Adam (gradient)": run_adam(cfg, problem, param, theta0, n, args.budget)}
        for method in ("Nelder-Mead", "Powell"):
            runs[method] = run_scipy(method, problem, param, theta0, n, args.budget)
        results["runs"][label] = {m: {"seconds": [r[0] for r in tr], "rollouts": [r[1] for r in tr],
                                      "best_loss": [r[2] for r in tr]} for m, tr in runs.items()}
        for m, tr in runs.items():
            print(f"{label} {m}: {len(tr)} evaluations, best loss {tr[-1][2]:.6g} (start {tr[0][2]:.6g})", file=sys.stderr)
    Path(args.out).write_text(json.dumps(results, indent=1) + "\n")
    plot(results, args.plot)
    print(f"wrote {args.out} and {args.plot}", file=sys.stderr)
    return 0


def plot(results, path) -> None:
    """Best loss against wall time (left) and rollouts (right), one row per setup."""
    from furuta_jax.output.figure import subplots

    setups = list(results["runs"])
    fig, axes = subplots(len(setups), 2, figsize=(10, 3.6 * len(setups)), squeeze=False)
    for row, label in enumerate(setups):
        for m, (name, r) in enumerate(results["runs"][label].items()):
            for col, key in enumerate(("seconds", "rollouts")):
                axes[row][col].semilogy(r[key], r["best_loss"], drawstyle="steps-post", color=f"C{m}", label=name)
        axes[row][0].set_ylabel(f"{label}\nbest training loss (rad^2 s^2)")
        for ax in axes[row]:
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(loc="best", fontsize=8)
    axes[-1][0].set_xlabel("wall time (s, after compilation)")
    axes[-1][1].set_xlabel("rollouts (simulated cases)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    sys.exit(main())

"""Experiment: the search strategies on the same budget, 7 gains and 11 gains.

    .venv/bin/python -m experiments.search_compare [--max-rollouts 480] [--only 7]

For each gain set (7: p1..p4, c1, c2, gamma; 11: those and K, all in the design
coordinates ``space="design"``) and each search (``adam``: one guarded Adam run, the
batched code with one start; ``multistart``; ``cmaes``; ``cmaes+adam``), runs the search on
the training cases of :data:`SETTINGS` (6 cases, 5 s) from the paper's gains until the
budget of rollouts (simulated trajectories, ``--max-rollouts``; or of wall seconds,
``--max-seconds``) is spent, then evaluates the best gains on the held-out cases. A gradient
rollout costs several value rollouts and its program compiles longer: the figure shows the
loss against both, wall time with compilation included. Writes experiments/results/search_compare.json (curves of the best
training loss against wall seconds and rollouts, held-out mean ITSE(phi1) + ITSE(phi2)
relative to the paper's gains, the load average) and docs/img/search_compare.png.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from furuta_jax.output.figure import save_figure, subplots  # noqa: E402
from furuta_jax.output.io import write_json  # noqa: E402
from furuta_jax.tuning.config import TuneConfig  # noqa: E402
from furuta_jax.tuning.loop import build_problem, make_optimizer, tuned_controller  # noqa: E402
from furuta_jax.tuning.parametrization import to_unconstrained  # noqa: E402
from furuta_jax.tuning.report import evaluate_controller  # noqa: E402
from furuta_jax.tuning.search import batched, multistart, run_search  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SEARCHES = ("adam", "multistart", "cmaes", "cmaes+adam")
GAIN_SETS = {"7": ["ndo_smc"], "11": ["ndo_smc", "K"]}
SETTINGS = {"space": "design", "K": "printed", "train_cases": 6, "heldout_cases": 16, "train_seed": 0, "heldout_seed": 1,
            "include_paper_cases": True, "t_final": 5.0, "dt": 1e-3, "solver": "lawson_rk4", "learning_rate": 0.1,
            "starts": 8, "sigma": 1.0, "steps": 10000}
"""Shared settings (``tuning.TuneConfig`` keys); the budget stops every run."""


def itse_sum(records, keep):
    return float(np.mean([records[i]["itse_phi1"] + records[i]["itse_phi2"] for i in keep])) if keep else None


def run_one(gains: str, search: str, max_rollouts: int, max_seconds: float) -> dict:
    cfg = TuneConfig.from_dict({**SETTINGS, "tune": GAIN_SETS[gains], "search": "multistart" if search == "adam" else search,
                                "max_rollouts": max_rollouts, "max_seconds": max_seconds,
                                "starts": 12 if search.startswith("cmaes") else 8})
    param = cfg.parametrization()
    train, heldout = cfg.case_sets()
    problem = build_problem(cfg, train)
    value, value_and_grad = batched(problem, param, cfg.grad_mode)
    theta0 = np.asarray(to_unconstrained(cfg.start_values(), param))
    load = os.getloadavg()
    t0 = time.perf_counter()
    if search == "adam":
        stop = {"tol": 0.0, "window": 20, "patience": 0, "max_rollouts": max_rollouts, "max_seconds": max_seconds}
        found = multistart(value_and_grad, theta0[None], make_optimizer(cfg), steps=cfg.steps, stop=stop,
                           rollouts_per_eval=len(train), t_start=t0)
    else:
        found = run_search(cfg, value, value_and_grad, theta0, len(train))
    wall = time.perf_counter() - t0
    ctrl = tuned_controller(cfg, param, problem.base, jnp.asarray(found["theta"]))
    config = cfg.sim_config()
    tuned = evaluate_controller(ctrl, heldout, config, cfg.weights, cfg.nominal())
    paper = evaluate_controller(cfg.paper_controller(), heldout, config, cfg.weights, cfg.nominal())
    ok = lambda recs: [i for i, r in enumerate(recs) if r["status"] == "stabilized"]  # noqa: E731
    common = sorted(set(ok(tuned)) & set(ok(paper)))
    h = found["history"]
    out = {"gains": gains, "search": search, "best_loss": found["loss"], "stopped": found["stopped"], "wall_s": round(wall, 1),
           "first_step_s": h[0]["seconds"], "steps": len(h), "rollouts": h[-1]["rollouts"],
           "load_before": [round(x, 2) for x in load], "load_after": [round(x, 2) for x in os.getloadavg()],
           "curve": {"seconds": [r["seconds"] for r in h], "rollouts": [r["rollouts"] for r in h],
                     "best_loss": [r["best_loss"] for r in h]},
           "heldout": {"n": len(heldout), "stabilized_paper": len(ok(paper)), "stabilized_tuned": len(ok(tuned)),
                       "lost_vs_paper": sorted(set(ok(paper)) - set(ok(tuned))), "common": len(common),
                       "ratio_itse_sum": (itse_sum(tuned, common) / itse_sum(paper, common)) if common else None},
           "theta": np.asarray(found["theta"]).tolist()}
    print(f"{gains} gains, {search}: best {found['loss']:.5g} ({found['stopped']}, {out['rollouts']} rollouts, {wall:.0f} s, "
          f"load {load[0]:.1f}); held-out ratio {out['heldout']['ratio_itse_sum']}, lost {out['heldout']['lost_vs_paper']}",
          file=sys.stderr)
    return out


def plot(runs: list[dict], path: Path) -> None:
    sets = sorted({r["gains"] for r in runs}, key=int)
    fig, axes = subplots(len(sets), 2, figsize=(10, 3.6 * len(sets)), squeeze=False)
    for row, g in enumerate(sets):
        for r in (r for r in runs if r["gains"] == g):
            for col, key in enumerate(("seconds", "rollouts")):
                axes[row, col].semilogy(r["curve"][key], r["curve"]["best_loss"], label=r["search"])
        axes[row, 0].set_xlabel("wall time (s; compile included, a later run reuses earlier runs' programs)")
        axes[row, 1].set_xlabel("rollouts (simulated trajectories)")
        for ax in axes[row]:
            ax.set_ylabel(f"best training loss, {g} gains")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle("Search strategies on the same rollout budget (design coordinates, from the paper's gains; "
                 "6 training cases, 5 s; shared 2-core CPU, load 4-7)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--max-rollouts", type=int, default=480, help="rollout budget per run (0: none)")
    p.add_argument("--max-seconds", type=float, default=0.0, help="wall-second budget per run, compile included (0: none)")
    p.add_argument("--only", choices=tuple(GAIN_SETS), help="one gain set (results/search_compare_<set>.json)")
    p.add_argument("--searches", default=",".join(SEARCHES))
    p.add_argument("--plot-only", action="store_true", help="only draw the figure from the results files")
    args = p.parse_args(argv)
    results = ROOT / "experiments" / "results"
    for g in ([] if args.plot_only else ([args.only] if args.only else list(GAIN_SETS))):
        runs = []
        for s in args.searches.split(","):
            runs.append(run_one(g, s, args.max_rollouts, args.max_seconds))
            write_json(results / f"search_compare_{g}.json",
                       {"settings": SETTINGS, "max_rollouts": args.max_rollouts, "max_seconds": args.max_seconds,
                        "runs": runs, "command": "python -m experiments.search_compare " + " ".join(argv or [])})
    runs = [r for g in GAIN_SETS if (results / f"search_compare_{g}.json").exists()
            for r in json.loads((results / f"search_compare_{g}.json").read_text())["runs"]]
    plot(runs, ROOT / "docs" / "img" / "search_compare.png")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

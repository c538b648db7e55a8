"""Experiment: the search strategies on the same budget, in both coordinate spaces, 7 gains and 11 gains.

    .venv/bin/python -m experiments.search_compare [--max-rollouts 480] [--only 7] [--spaces gains,design]

For each gain set (7: p1..p4, c1, c2, gamma; 11: those and K), each coordinate space
(``gains``: log gains, the signed log of K; ``design``: observer and sliding poles,
:mod:`furuta_jax.tuning.design`) and each search (``adam``: one guarded Adam run, the batched
code with one start; ``multistart``; ``cmaes``; ``cmaes+adam``), runs the search on the
training cases of :data:`SETTINGS` (6 cases, 5 s) from the paper's gains until the budget of
rollouts (simulated trajectories, ``--max-rollouts``; or of wall seconds, ``--max-seconds``)
is spent, then evaluates the best gains on the held-out cases. Each run is a fresh process
(``--same-process``: one process), so its wall time includes the compilation of its own
programs. A gradient rollout costs several value rollouts and its program compiles longer:
the figure shows the loss against both. Writes experiments/results/search_compare_<set>.json
after every run (curves of the best training loss against wall seconds and rollouts,
held-out mean ITSE(phi1) + ITSE(phi2) relative to the paper's gains, the load average; a rerun
with the same settings skips the runs it holds) and docs/img/search_compare.png; prints a
Markdown table of the runs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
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
from furuta_jax.tuning.parametrization import SPACES, to_unconstrained  # noqa: E402
from furuta_jax.tuning.report import evaluate_controller  # noqa: E402
from furuta_jax.tuning.search import batched, multistart, run_search  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
SEARCHES = ("adam", "multistart", "cmaes", "cmaes+adam")
GAIN_SETS = {"7": ["ndo_smc"], "11": ["ndo_smc", "K"]}
SETTINGS = {"K": "printed", "train_cases": 6, "heldout_cases": 16, "train_seed": 0, "heldout_seed": 1,
            "include_paper_cases": True, "t_final": 5.0, "dt": 1e-3, "solver": "lawson_rk4", "learning_rate": 0.1,
            "starts": 8, "sigma": 1.0, "steps": 10000}
"""Shared settings (``tuning.TuneConfig`` keys; ``space`` is the experiment's axis); the budget stops every run."""


def itse_sum(records, keep):
    return float(np.mean([records[i]["itse_phi1"] + records[i]["itse_phi2"] for i in keep])) if keep else None


def run_one(gains: str, space: str, search: str, max_rollouts: int, max_seconds: float) -> dict:
    cfg = TuneConfig.from_dict({**SETTINGS, "space": space, "tune": GAIN_SETS[gains],
                                "search": "multistart" if search == "adam" else search,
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
    out = {"gains": gains, "space": space, "search": search, "best_loss": found["loss"], "stopped": found["stopped"],
           "wall_s": round(wall, 1), "first_step_s": h[0]["seconds"], "steps": len(h), "rollouts": h[-1]["rollouts"],
           "load_before": [round(x, 2) for x in load], "load_after": [round(x, 2) for x in os.getloadavg()],
           "curve": {"seconds": [r["seconds"] for r in h], "rollouts": [r["rollouts"] for r in h],
                     "best_loss": [r["best_loss"] for r in h]},
           "heldout": {"n": len(heldout), "stabilized_paper": len(ok(paper)), "stabilized_tuned": len(ok(tuned)),
                       "lost_vs_paper": sorted(set(ok(paper)) - set(ok(tuned))), "common": len(common),
                       "ratio_itse_sum": (itse_sum(tuned, common) / itse_sum(paper, common)) if common else None},
           "theta": np.asarray(found["theta"]).tolist()}
    print(f"{gains} gains, {space}, {search}: best {found['loss']:.5g} ({found['stopped']}, {out['rollouts']} rollouts, "
          f"{wall:.0f} s, load {load[0]:.1f}); held-out ratio {out['heldout']['ratio_itse_sum']}, "
          f"lost {out['heldout']['lost_vs_paper']}", file=sys.stderr, flush=True)
    return out


def _header(max_rollouts: int, max_seconds: float) -> dict:
    return {"settings": SETTINGS, "max_rollouts": max_rollouts, "max_seconds": max_seconds}


def load_runs(gains: str, max_rollouts: int | None = None, max_seconds: float | None = None) -> list[dict]:
    """The runs stored for a gain set (all of them, or those made with this budget and :data:`SETTINGS`)."""
    path = RESULTS / f"search_compare_{gains}.json"
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    if max_rollouts is not None and {k: data.get(k) for k in _header(0, 0)} != _header(max_rollouts, max_seconds):
        return []
    return [{"space": "design", **r} for r in data["runs"]]  # files made before the space axis hold design runs


def store(run: dict, max_rollouts: int, max_seconds: float, command: str) -> None:
    """Add (or replace) ``run`` in its gain set's results file (atomic write)."""
    key = (run["space"], run["search"])
    runs = [r for r in load_runs(run["gains"], max_rollouts, max_seconds) if (r["space"], r["search"]) != key]
    order = {(sp, s): i for i, (sp, s) in enumerate((sp, s) for sp in SPACES for s in SEARCHES)}
    runs = sorted(runs + [run], key=lambda r: order[(r["space"], r["search"])])
    write_json(RESULTS / f"search_compare_{run['gains']}.json",
               {**_header(max_rollouts, max_seconds), "runs": runs, "command": command})


STYLE = {"gains": "--", "design": "-"}
COLOR = dict(zip(SEARCHES, ("C0", "C1", "C2", "C3")))


def plot(runs: list[dict], path: Path) -> None:
    sets = sorted({r["gains"] for r in runs}, key=int)
    fig, axes = subplots(len(sets), 2, figsize=(11, 3.9 * len(sets)), squeeze=False)
    for row, g in enumerate(sets):
        for r in (r for r in runs if r["gains"] == g):
            for col, key in enumerate(("seconds", "rollouts")):
                axes[row, col].semilogy(r["curve"][key], r["curve"]["best_loss"], STYLE[r["space"]],
                                        color=COLOR[r["search"]], label=f"{r['search']}, {r['space']}")
        axes[row, 0].set_xlabel("wall time (s; each run a fresh process, its compilation included)")
        axes[row, 1].set_xlabel("rollouts (simulated trajectories)")
        for ax in axes[row]:
            ax.set_ylabel(f"best training loss, {g} gains")
            ax.grid(True, which="both", alpha=0.3)
        axes[row, 1].legend(fontsize=7, ncol=2)
    loads = [r["load_before"][0] for r in runs]
    fig.suptitle("Search strategies on the same rollout budget, gain coordinates (dashed) and design coordinates "
                 f"(solid), from the paper's gains;\n6 training cases, 5 s; shared 2-core CPU, 1-min load "
                 f"{min(loads):.1f}-{max(loads):.1f}", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def table(runs: list[dict]) -> str:
    """Markdown table of the runs (best training loss, held-out ratio to the paper's gains, wall time)."""
    lines = ["| gains | space | search | best training loss | held-out ITSE / paper's | lost | wall s | load |",
             "|---|---|---|---|---|---|---|---|"]
    for r in runs:
        h = r["heldout"]
        ratio = "-" if h["ratio_itse_sum"] is None else f"{h['ratio_itse_sum']:.3f}"
        lines.append(f"| {r['gains']} | {r['space']} | {r['search']} | {r['best_loss']:.4g} | {ratio} | "
                     f"{len(h['lost_vs_paper'])} | {r['wall_s']:.0f} | {r['load_before'][0]:.1f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--max-rollouts", type=int, default=480, help="rollout budget per run (0: none)")
    p.add_argument("--max-seconds", type=float, default=0.0, help="wall-second budget per run, compile included (0: none)")
    p.add_argument("--only", choices=tuple(GAIN_SETS), help="one gain set (results/search_compare_<set>.json)")
    p.add_argument("--spaces", default=",".join(SPACES))
    p.add_argument("--searches", default=",".join(SEARCHES))
    p.add_argument("--same-process", action="store_true", help="run every search in this process (later runs reuse "
                   "compiled programs: their wall times leave compilation out)")
    p.add_argument("--run", help=argparse.SUPPRESS)  # SET:SPACE:SEARCH, one run (the fresh process of each)
    p.add_argument("--plot-only", action="store_true", help="only draw the figure and print the table from the results")
    args = p.parse_args(argv)
    command = (f"python -m experiments.search_compare --max-rollouts {args.max_rollouts}"
               + (f" --max-seconds {args.max_seconds:g}" if args.max_seconds else ""))
    if args.run:
        g, space, search = args.run.split(":")
        store(run_one(g, space, search, args.max_rollouts, args.max_seconds), args.max_rollouts, args.max_seconds,
              command)
        return 0
    for g in ([] if args.plot_only else ([args.only] if args.only else list(GAIN_SETS))):
        done = {(r["space"], r["search"]) for r in load_runs(g, args.max_rollouts, args.max_seconds)}
        for space in args.spaces.split(","):
            for s in args.searches.split(","):
                if (space, s) in done:
                    continue
                if args.same_process:
                    store(run_one(g, space, s, args.max_rollouts, args.max_seconds), args.max_rollouts,
                          args.max_seconds, command)
                    continue
                child = [sys.executable, "-m", "experiments.search_compare", "--run", f"{g}:{space}:{s}",
                         "--max-rollouts", str(args.max_rollouts), "--max-seconds", str(args.max_seconds)]
                if subprocess.run(child, cwd=ROOT).returncode:
                    print(f"{g} gains, {space}, {s}: the run failed", file=sys.stderr)
    runs = [r for g in GAIN_SETS for r in load_runs(g)]
    if runs:
        plot(runs, ROOT / "docs" / "img" / "search_compare.png")
        print(table(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())

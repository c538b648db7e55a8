"""The IC-(2) stall of the joint-K run: does a backtracking line search move it?

    .venv/bin/python -m experiments.tune_ic2_stall [--iters 8]

Starts from the committed experiment-2 gains (``experiments/results/tune_joint_K_tuned.json``, the best
iterate where Adam with the guard stalled on IC-(2)'s stability boundary) with the experiment's
training cases and objective, and takes steps along the normalised negative gradient (in the log-gain
coordinates) with a backtracking line search: step lengths 0.1, 0.03, 0.01, 0.003, 0.001, the first
that lowers the loss without a new failed training case is accepted; none: stop (``--project``: instead
continue along the other cases' gradient projected orthogonal to the gradient of the case that fell).
Then the held-out cases (24) are simulated for the start and the result. Writes
experiments/results/tune_ic2_stall.json (``--project``: tune_ic2_stall_projected.json).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STEPS = (0.1, 0.03, 0.01, 0.003, 0.001)


def main(argv=None) -> int:
    jax.config.update("jax_enable_x64", True)
    p = argparse.ArgumentParser(prog="experiments/tune_ic2_stall.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--iters", type=int, default=8, help="line-search iterations (default 8)")
    p.add_argument("--project", action="store_true",
                   help="after a failed search, step along the level set of the case(s) that fell (projected gradient)")
    args = p.parse_args(argv)
    sys.path.insert(0, str(ROOT / "experiments"))
    from tune_joint_K import SETTINGS

    from furuta_jax.controllers import NdoSmc
    from furuta_jax.sim.simulation import STABILIZED
    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.loop import build_problem
    from furuta_jax.tuning.objective import objective_value, value_and_grad
    from furuta_jax.tuning.parametrization import build_controller, to_unconstrained
    from furuta_jax.tuning.report import evaluate_controller, summarize, tuned_gains

    t0 = time.perf_counter()
    tuned = json.loads((ROOT / "experiments" / "results" / "tune_joint_K_tuned.json").read_text())
    start = {k: tuned[k] for k in ("p1", "p2", "p3", "p4", "c1", "c2", "gamma")}
    cfg = TuneConfig.from_dict({**SETTINGS, "K": list(tuned["K"]), "start": start})
    train, heldout = cfg.case_sets()
    problem = build_problem(cfg, train)
    param = cfg.parametrization()
    theta = to_unconstrained(cfg.start_values(), param)
    history, boundary, sub = [], [], None
    for it in range(args.iters + 1):
        (loss, aux), g = value_and_grad(theta, problem, param)
        failed = set(np.flatnonzero(np.asarray(aux.status) != STABILIZED).tolist())
        rec = {"iter": it, "loss": float(loss), "failed": sorted(failed), "grad_norm": float(jnp.linalg.norm(g)),
               "seconds": round(time.perf_counter() - t0, 1), "tried": []}
        history.append(rec)
        print(json.dumps(rec), file=sys.stderr)
        if it == args.iters:
            break
        d = -g / jnp.linalg.norm(g)
        if args.project and boundary:
            # move along the boundary case's level set: the other cases' gradient without its component along
            # the boundary cases' gradient (a projected step; costs one gradient of each sub-batch)
            (_, _), g_b = value_and_grad(theta, sub[0], param)
            (_, _), g_r = value_and_grad(theta, sub[1], param)
            n = g_b / jnp.linalg.norm(g_b)
            t = g_r - jnp.dot(g_r, n) * n
            d = -t / jnp.linalg.norm(t)
            rec["projected"] = True
        for h in STEPS:
            v, a = objective_value(theta + h * d, problem, param)
            new_failed = set(np.flatnonzero(np.asarray(a.status) != STABILIZED).tolist())
            ok = float(v) < float(loss) and new_failed <= failed
            rec["tried"].append({"step": h, "loss": float(v), "new_failures": sorted(new_failed - failed), "accepted": ok})
            if ok:
                theta = theta + h * d
                break
        else:
            new = sorted(set().union(*(set(t["new_failures"]) for t in rec["tried"])))
            if args.project and not boundary and new:
                boundary = new
                keep = [i for i in range(len(train)) if i not in boundary]
                sub = (build_problem(cfg, [train[i] for i in boundary]), build_problem(cfg, [train[i] for i in keep]))
                print(f"boundary case(s) {boundary}: projected steps from here", file=sys.stderr)
                continue
            print("no step length lowers the loss without a new failure: stop", file=sys.stderr)
            break
    c = build_controller(theta, param, problem.base, problem.Q, problem.R)
    result = NdoSmc.paper(K=np.asarray(c.K), p=np.asarray(c.p), c1=float(c.c1), c2=float(c.c2), gamma=float(c.gamma))
    ctrls = {"paper": cfg.paper_controller(), "start": cfg.start_controller(), "tuned": result}
    recs = {n: evaluate_controller(k, heldout, cfg.sim_config(), cfg.weights) for n, k in ctrls.items()}
    s = summarize(recs)
    doc = {"config": {"start": "experiments/results/tune_joint_K_tuned.json", "iters": args.iters, "steps": list(STEPS),
                      "project": args.project, "boundary_cases": boundary,
                      "committed_best_loss": tuned["history"]["best_loss"]},
           "history": history, "heldout": {n: {k: s[n][k] for k in ("stabilized", "mean_itse_phi1", "lost_vs_paper")}
                                           for n in ctrls},
           "heldout_common": s["common"], "gains": tuned_gains(result, cfg, param), "wall_s": round(time.perf_counter() - t0, 1)}
    out = ROOT / "experiments" / "results" / ("tune_ic2_stall_projected.json" if args.project else "tune_ic2_stall.json")
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(doc["heldout"]), f"loss {history[0]['loss']:.6g} -> {history[-1]['loss']:.6g}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

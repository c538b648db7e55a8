"""What binds the 2 N m result: its held-out ratio and training cases around the tuned gains, at a finer step.

    .venv/bin/python -m experiments.tune_umax2_frontier            # dt = 1.25e-4 s, with the CMA-ES polish
    .venv/bin/python -m experiments.tune_umax2_frontier --polish 0  # the steps alone
    .venv/bin/python -m experiments.tune_umax2_frontier --without 18  # and a search without training case 18

Starts from ``experiments/results/tune_global_umax2_tuned.json`` (tuned at dt = 2.5e-4 s, c2 on the step-size
rule's bound there) and evaluates, at ``--dt`` (finer, so points beyond that bound can be simulated), the
tuned gains and points one step away along single design coordinates (``tuning.design``: c2 scaled, the
sliding poles a, omega, zeta faster or slower, |K B|, the arm observer, c1, gamma) or with a setting outside
them changed (the compensation, Omega, c1 tenfold). For each point: the
step-size rule's limit on the run's plants (the training plants and the corners of the parameter box),
the training cases it loses (those the run tuned on, all of which the paper's gains stabilize at 2 N m)
and its mean J there, and on the run's held-out cases (seed 1) and on a second held-out draw (seed 2,
``experiments.heldout_seed``) the ratio of mean ITSE(phi1) + ITSE(phi2) to the paper's gains over the cases
both stabilize and the cases lost. With ``--polish G`` a CMA-ES run (population 12, step 0.02) from the
tuned gains on the run's training objective at ``--dt`` for at most G generations is evaluated the same way;
with ``--without I`` a second one (step 0.3, at the run's dt, at most 100 generations) on the training cases
less case I: what holding that case costs, and what it protects.
Writes experiments/results/tune_global_umax2_frontier.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
SOURCE = RESULTS / "tune_global_umax2_tuned.json"
DESIGN_NAMES = {"p1": "log omega_n (arm observer)", "p2": "log zeta (arm observer)", "p3": "log omega_n (pendulum observer)",
                "p4": "log zeta (pendulum observer)", "c1": "log c1", "c2": "log c2", "gamma": "logit gamma",
                "K1": "log |K B|", "K2": "log a (real sliding pole)", "K3": "log omega (sliding pair)",
                "K4": "log zeta (sliding pair)"}
"""What each theta entry of the design coordinates is (``tuning.design``)."""
STEPS = [{"c2": math.log(f)} for f in (0.8, 1.25, 1.5, 2.0)] + [
    {"K2": 0.05}, {"K2": 0.1}, {"K2": -0.05}, {"K3": 0.05}, {"K3": -0.05}, {"K4": 0.05}, {"K4": -0.05}, {"K1": 0.2},
    {"K2": 0.1, "c2": math.log(1.5)}, {"p1": 0.2}, {"c1": 0.2}, {"gamma": 0.2}]
"""The points evaluated besides the tuned gains: theta offsets (design coordinates)."""
VARIANTS = [{"compensation": "unweighted"}, {"Omega": 0.5}, {"Omega": 0.005}, {"c1": 10.0}]
"""Changes outside theta applied to the tuned controller: another compensation, the boundary layer Omega set, c1 scaled by the value."""


def _ratio(records, paper) -> dict:
    ok = np.array([r["status"] == "stabilized" for r in records])
    okp = np.array([r["status"] == "stabilized" for r in paper])
    both = ok & okp
    mean = lambda rs: float(np.mean([r["itse_phi1"] + r["itse_phi2"] for r, b in zip(rs, both) if b]))  # noqa: E731
    return {"ratio": mean(records) / mean(paper), "common": int(both.sum()), "stabilized": int(ok.sum()),
            "lost": [int(i) for i in np.flatnonzero(okp & ~ok)], "max_abs_u": float(max(r["max_abs_u"] for r in records))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.tune_umax2_frontier", description=__doc__.splitlines()[0])
    p.add_argument("--dt", type=float, default=1.25e-4, help="step of every evaluation, s (default 1.25e-4)")
    p.add_argument("--polish", type=int, default=60, metavar="G", help="CMA-ES generations of the polish (0: none)")
    p.add_argument("--without", type=int, metavar="I",
                   help="also search (CMA-ES, step 0.3, at the run's dt) on the training cases less case I (an index)")
    p.add_argument("--out", default=str(RESULTS / "tune_global_umax2_frontier.json"), help="the JSON written (default: %(default)s)")
    args = p.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from experiments.heldout_seed import draw_cases
    from furuta_jax.output.io import write_json
    from furuta_jax.sim.member_steps import rule_limit
    from furuta_jax.tuning.batch_value import value_program
    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.loop import build_problem
    from furuta_jax.tuning.parametrization import build_controller, from_unconstrained, to_unconstrained
    from furuta_jax.tuning.report import evaluate_controller
    from furuta_jax.tuning.search import cmaes
    from furuta_jax.tuning.steprule import StepRule, rule_plants

    t0, load0 = time.perf_counter(), [round(x, 2) for x in os.getloadavg()]
    tuned = json.loads(SOURCE.read_text())
    stored = {k: v for k, v in tuned["config"].items() if k != "command"}
    cfg = TuneConfig.from_stored(stored).replace(dt=args.dt)
    config, param = cfg.sim_config(), cfg.parametrization()
    train, seed1 = tuned["train"]["cases"], tuned["heldout"]["cases"]
    seed2 = draw_cases(stored, 2)
    problem = build_problem(cfg, train)
    plants = rule_plants(TuneConfig.from_stored(stored), train)
    paper = evaluate_controller(cfg.start_controller(), train + seed1 + seed2, config, cfg.weights, cfg.nominal())
    n1, n2 = len(train), len(train) + len(seed1)
    theta0 = np.asarray(to_unconstrained(tuned["history"]["best_values"], param))

    def point(theta, label, offset=None, change=None) -> dict:
        ctrl = build_controller(jnp.asarray(theta), param, problem.base)
        if change:
            ctrl = dataclasses.replace(ctrl, **{k: ctrl.c1 * v if k == "c1" else v for k, v in change.items()})
        limit = rule_limit(ctrl, plants, config)
        rec = {"label": label, "offset": offset or {}, "change": change or {}, "rule_limit_s": limit,
               "gains": {k: float(v) for k, v in from_unconstrained(jnp.asarray(theta), param).items()}}
        if limit < args.dt * (1 - 1e-12):
            return {**rec, "skipped": f"beyond the step-size rule at dt = {args.dt:g} s"}
        recs = evaluate_controller(ctrl, train + seed1 + seed2, config, cfg.weights, cfg.nominal())
        tr = recs[:n1]
        lost = [i for i, r in enumerate(tr) if r["status"] != "stabilized"]
        rec.update(within_rule_at_run_dt=bool(limit >= float(stored["dt"]) * (1 - 1e-12)),
                   train={"lost": lost, "lost_cases": [{"ic": train[i]["ic"], "m2_scale": train[i]["scale"].get("m2", 1.0),
                                                        "status": tr[i]["status"]} for i in lost],
                          "mean_J_of_stabilized": float(np.mean([r["J"] for r in tr if r["status"] == "stabilized"]))},
                   seed1=_ratio(recs[n1:n2], paper[n1:n2]), seed2=_ratio(recs[n2:], paper[n2:]))
        print(f"{label}: limit {limit:.4g} s, train lost {lost or 'none'}, seed 1 {rec['seed1']['ratio']:.4f} "
              f"(lost {rec['seed1']['lost'] or 'none'}), seed 2 {rec['seed2']['ratio']:.4f} (lost {rec['seed2']['lost'] or 'none'})",
              file=sys.stderr, flush=True)
        return rec

    points = [point(theta0, "tuned (committed)")]
    names = list(param.names)
    for offset in STEPS:
        theta = theta0.copy()
        for name, step in offset.items():
            theta[names.index(name)] += step
        label = ", ".join(f"{DESIGN_NAMES[n]} {s:+.3g}" for n, s in offset.items())
        points.append(point(theta, label, offset))
    for change in VARIANTS:
        label = ", ".join(f"c1 x {v:g}" if k == "c1" else f"{k} = {v}" for k, v in change.items())
        points.append(point(theta0, label, change=change))
    def search(cases, dt, sigma, generations, label) -> dict:
        """CMA-ES (population 12) from the committed gains on the run's objective over ``cases`` at ``dt``, kept to
        the step-size rule of that dt; its best point is evaluated as the others."""
        cfg_s = cfg.replace(dt=dt)
        prob = build_problem(cfg_s, cases)
        value = value_program(prob, param, calls=generations + 1)
        rule = StepRule(param, prob.base, rule_plants(cfg_s, cases), cfg_s.sim_config(), *cfg_s.start_Q())
        found = cmaes(lambda th: value(th)[0], theta0, sigma=sigma, population=12, generations=generations,
                      stop={"tol": 1e-3, "window": 20, "patience": 20, "max_rollouts": 0, "max_seconds": 0}, rule=rule)
        points.append(point(np.asarray(found["theta"]), label))
        return {"dt": dt, "sigma": sigma, "population": 12, "training_cases": len(cases),
                "generations": len(found["history"]), "stopped": found["stopped"],
                "start_loss": float(value(theta0[None])[0][0]), "best_loss": float(found["loss"])}

    polish = search(train, args.dt, 0.02, args.polish, "CMA-ES polish at this dt") if args.polish else None
    without = None
    if args.without is not None:
        rest = [c for i, c in enumerate(train) if i != args.without]
        without = {"case": args.without, **search(rest, float(stored["dt"]), 0.3, 100,
                                                  f"CMA-ES without training case {args.without}")}
    doc = {"source": str(SOURCE.relative_to(ROOT)), "dt": args.dt, "run_dt": stored["dt"], "u_max": stored["u_max"],
           "cases": {"train": len(train), "seed1": len(seed1), "seed2": len(seed2)},
           "paper_stabilized": {"train": sum(r["status"] == "stabilized" for r in paper[:n1]),
                                "seed1": sum(r["status"] == "stabilized" for r in paper[n1:n2]),
                                "seed2": sum(r["status"] == "stabilized" for r in paper[n2:])},
           "coordinates": DESIGN_NAMES, "points": points, "polish": polish, "without": without,
           "wall_s": round(time.perf_counter() - t0, 1), "load_average_start": load0,
           "load_average_end": [round(x, 2) for x in os.getloadavg()],
           "command": "python -m experiments.tune_umax2_frontier" + ("" if args.polish == 60 else f" --polish {args.polish}")
           + ("" if args.dt == 1.25e-4 else f" --dt {args.dt:g}") + ("" if args.without is None else f" --without {args.without}")}
    write_json(Path(args.out), doc)
    print(f"{args.out}: {len(points)} points in {doc['wall_s']} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

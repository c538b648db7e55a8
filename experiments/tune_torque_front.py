"""Torque-performance front: held-out mean ITSE and stabilized count of the paper's gains, K_LQR
(the paper's other gains) and every committed tuned gain set, at u_max in {1, 2, 5, unlimited} N m.

    .venv/bin/python -m experiments.tune_torque_front

The held-out set is the experiments' (``tuning.experiment.COMMON``: 16 broad + 8 hard cases around
IC-(2), seeds 1 and 1001), simulated with Lawson RK4 at dt = 1e-3 s over 20 s, the paper's
disturbances on, the actuator saturated at u_max inside the loop. Means are over (a) the cases
each controller stabilizes at that budget and (b) the cases that every controller stabilizes at
that budget (a fair comparison). Writes experiments/results/tune_torque_front.{json,md} and
docs/img/tune_torque_front.png.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
BUDGETS = (1.0, 2.0, 5.0, None)
SETS = ("tune_fixed_K", "tune_joint_K", "tune_lqr_weights", "tune_fixed_K_umax2", "tune_joint_K_umax2",
        "tune_lqr_weights_umax2")


def controllers():
    """{label: controller}: the paper's gains, K_LQR, and each committed tuned set that exists."""
    from furuta_jax.controllers import NdoSmc
    from furuta_jax.sim.evaluate import controller_from_gains

    out = {"paper": NdoSmc.paper(), "K_LQR": NdoSmc.paper(K="lqr")}
    for name in SETS:
        path = RESULTS / f"{name}_tuned.json"
        if path.exists():
            out[name.replace("tune_", "")] = controller_from_gains(json.loads(path.read_text()))
    return out


def main() -> int:
    jax.config.update("jax_enable_x64", True)
    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.experiment import COMMON
    from furuta_jax.tuning.report import evaluate_controller, worst_case

    t0 = time.perf_counter()
    _, heldout = TuneConfig.from_dict(COMMON).case_sets()
    weights = {"phi1": 1.0, "phi2": 1.0, "effort": 0.0, "chattering": 0.0}
    ctrls = controllers()
    rows = {}
    for u in BUDGETS:
        cfg = TuneConfig.from_dict({**COMMON, **({"u_max": u} if u is not None else {})})
        recs = {n: evaluate_controller(c, heldout, cfg.sim_config(), weights) for n, c in ctrls.items()}
        ok = {n: [r["status"] == "stabilized" for r in v] for n, v in recs.items()}
        common = [i for i in range(len(heldout)) if all(ok[n][i] for n in recs)]
        key = "unlimited" if u is None else f"{u:g}"
        rows[key] = {n: {"stabilized": int(sum(ok[n])),
                         "mean_itse_phi1_own": float(np.mean([r["itse_phi1"] for r, s in zip(v, ok[n]) if s])) if any(ok[n]) else None,
                         "mean_itse_phi1_common": float(np.mean([v[i]["itse_phi1"] for i in common])) if common else None,
                         "max_abs_u": float(max(r["max_abs_u"] for r in v)),
                         **{k: w for k, w in worst_case(v).items() if k in ("worst_case", "worst_itse_phi1", "failed_cases")}}
                     for n, v in recs.items()}
        rows[key]["_common"] = len(common)
        print(f"u_max {key}: done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    doc = {"config": {**{k: COMMON[k] for k in ("heldout_cases", "hard_heldout_cases", "heldout_seed", "t_final", "dt", "solver")},
                      "budgets_N_m": [u for u in BUDGETS], "n_heldout": len(heldout)},
           "front": rows, "wall_s": round(time.perf_counter() - t0, 1)}
    (RESULTS / "tune_torque_front.json").write_text(json.dumps(doc, indent=1) + "\n")
    (RESULTS / "tune_torque_front.md").write_text(markdown(doc))
    plot(doc, ROOT / "docs" / "img" / "tune_torque_front.png")
    print(f"wrote {RESULTS}/tune_torque_front.{{json,md}} and docs/img/tune_torque_front.png", file=sys.stderr)
    return 0


def markdown(doc) -> str:
    from furuta_jax.output.markdown import table

    front = doc["front"]
    names = [n for n in next(iter(front.values())) if not n.startswith("_")]
    n = doc["config"]["n_heldout"]
    body = []
    for name in names:
        cells = []
        for key, row in front.items():
            r = row[name]
            own = "-" if r["mean_itse_phi1_own"] is None else f"{r['mean_itse_phi1_own']:.4g}"
            com = "-" if r["mean_itse_phi1_common"] is None else f"{r['mean_itse_phi1_common']:.4g}"
            cells.append(f"{r['stabilized']}/{n}; {own} / {com}")
        body.append([name, *cells])
    head = ["gains"] + [f"u_max {k}" + ("" if k == "unlimited" else " N m") for k in front]
    worst = [[name, *(("-" if row[name]["worst_case"] is None else f"#{row[name]['worst_case']}: {row[name]['worst_itse_phi1']:.4g}")
                      for row in front.values())] for name in names]
    return ("# Torque-performance front (held-out cases)\n\n"
            "Each cell: stabilized count; mean ITSE phi1 (rad^2 s^2) over the cases it stabilizes / over the cases "
            "every controller stabilizes at that budget (" + ", ".join(f"{k}: {row['_common']}" for k, row in front.items())
            + f" cases). {n} held-out cases (16 broad, 8 hard around IC-(2)), Lawson RK4, dt = 1e-3 s, 20 s, "
            "actuator saturated at u_max inside the loop.\n\n" + table(head, body) + "\n\n"
            "Worst held-out case each controller stabilizes (largest ITSE phi1 + ITSE phi2; case: ITSE phi1 in rad^2 s^2):\n\n"
            + table(head, worst) + "\n")


def plot(doc, path) -> None:
    from furuta_jax.output.figure import subplots

    front = doc["front"]
    keys = list(front)
    x = [float(k) if k != "unlimited" else 20.0 for k in keys]
    names = [n for n in front[keys[0]] if not n.startswith("_")]
    fig, (a1, a2) = subplots(1, 2, figsize=(11, 4.2))
    for i, name in enumerate(names):
        style = "--" if "umax" in name else "-"
        y = [front[k][name]["mean_itse_phi1_common"] for k in keys]
        a1.semilogy(x, [math.nan if v is None else v for v in y], style, marker="o", color=f"C{i}", label=name)
        a2.plot(x, [front[k][name]["stabilized"] for k in keys], style, marker="o", color=f"C{i}", label=name)
    for ax in (a1, a2):
        ax.set_xscale("log")
        ax.set_xticks(x)
        ax.set_xticklabels([k if k == "unlimited" else f"{k} N m" for k in keys])
        ax.set_xlabel("torque budget u_max (unlimited drawn at 20 N m)")
        ax.grid(True, which="both", alpha=0.3)
    a1.set_ylabel("mean ITSE phi1 (rad^2 s^2), cases all stabilize")
    a2.set_ylabel(f"stabilized held-out cases (of {doc['config']['n_heldout']})")
    a2.legend(loc="best", fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    sys.exit(main())

"""Experiment: the QUBE-Servo 2 tuned gains on the paper's varied plant, and where they sit in the design space.

    .venv/bin/python -m experiments.design_space

Evaluates the paper's gains and the gains of ``experiments/results/qube_servo2_tuned.json``
(tuned for another plant) on the held-out cases of the tuning experiments (the paper's
varied plant scaled per case, unlimited torque, 20 s, the shared seeds of
``tuning.experiment.COMMON``), and maps both to the design coordinates (``space="design"``:
observer (log omega_n, log zeta) per channel, sliding poles and log |K B|): a gain set is
inside the design space when its sliding motion and observer are stable (finite coordinates
that map back to the same gains). Writes experiments/results/design_space.json.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from furuta_jax.controllers import NdoSmc  # noqa: E402
from furuta_jax.output.io import read_json, write_json  # noqa: E402
from furuta_jax.tuning.config import TuneConfig  # noqa: E402
from furuta_jax.tuning.design import sliding_poles  # noqa: E402
from furuta_jax.tuning.experiment import COMMON  # noqa: E402
from furuta_jax.tuning.parametrization import from_unconstrained, gains_of, to_unconstrained  # noqa: E402
from furuta_jax.tuning.report import evaluate_controller  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"


def _itse_sum(records):
    ok = [r for r in records if r["status"] == "stabilized"]
    return float(np.mean([r["itse_phi1"] + r["itse_phi2"] for r in ok])) if ok else None, len(ok)


def main(argv=None) -> int:
    start = time.perf_counter()
    cfg = TuneConfig.from_dict({**COMMON, "tune": ["ndo_smc", "K"], "space": "design", "K": "printed"})
    _, heldout = cfg.case_sets()
    gains = read_json(RESULTS / "qube_servo2_tuned.json", "qube_servo2_tuned.json")
    paper = cfg.paper_controller()
    qube = NdoSmc.paper(K=np.asarray(gains["K"]), A=paper.A, B=paper.B, p=[gains[f"p{i + 1}"] for i in range(4)],
                        c1=gains["c1"], c2=gains["c2"], gamma=gains["gamma"], Omega=paper.Omega)
    param = cfg.parametrization()
    out = {"cases": {"heldout": len(heldout), "plant": "paper varied, scaled per case", "t_final": cfg.t_final,
                     "u_max": None, "seeds": {"heldout": cfg.heldout_seed}}, "controllers": {}}
    records = {}
    for name, ctrl in (("paper", paper), ("qube_servo2_tuned", qube)):
        recs = records[name] = evaluate_controller(ctrl, heldout, cfg.sim_config(), cfg.weights, cfg.nominal())
        mean, n_ok = _itse_sum(recs)
        values = gains_of(ctrl)
        theta = np.asarray(to_unconstrained(values, param))
        back = {k: float(v) for k, v in from_unconstrained(theta, param).items()}
        out["controllers"][name] = {
            "stabilized": n_ok, "mean_itse_sum": mean, "lost": [i for i, r in enumerate(recs) if r["status"] != "stabilized"],
            "K": [float(k) for k in ctrl.K], "K3_over_K1": float(ctrl.K[2] / ctrl.K[0]),
            "sliding_poles": [str(complex(np.round(z, 4))) for z in sliding_poles(ctrl.K, ctrl.A, ctrl.B)],
            "design_theta": dict(zip(param.names, theta.tolist())),
            "round_trip_max_rel_err": float(max(abs(back[k] / values[k] - 1) for k in back)),
            "inside": bool(np.all(np.isfinite(theta))),
        }
        print(f"{name}: {n_ok}/{len(heldout)} stabilized, mean ITSE(phi1)+ITSE(phi2) {mean:.4g}", file=sys.stderr)
    p, q = (out["controllers"][k]["mean_itse_sum"] for k in ("paper", "qube_servo2_tuned"))
    out["ratio_qube_to_paper"] = q / p  # each over the cases it stabilizes
    common = [i for i in range(len(heldout)) if all(i not in c["lost"] for c in out["controllers"].values())]
    sums = {k: float(np.mean([records[k][i]["itse_phi1"] + records[k][i]["itse_phi2"] for i in common])) for k in records}
    out["common_cases"] = {"n": len(common), **{f"mean_itse_sum_{k}": v for k, v in sums.items()},
                           "ratio": sums["qube_servo2_tuned"] / sums["paper"]}
    out["wall_s"] = round(time.perf_counter() - start, 1)
    out["command"] = "python -m experiments.design_space"
    write_json(RESULTS / "design_space.json", out)
    print(f"ratio {q / p:.4f} (on the {len(common)} common cases {out['common_cases']['ratio']:.4f}); wrote {RESULTS / 'design_space.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

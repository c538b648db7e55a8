"""Experiment: the QUBE-Servo 2 preset with every rig part on, tuned under rig draws, held out on other noise seeds.

    .venv/bin/python -m experiments.tune_global_qube

Tunes the redesigned NDO-SMC's observer and switching gains (p1..p4, c1, c2, gamma; K stays the
preset's K_LQR) in the design coordinates with the default search, every rig part on (DC motor
with its 10 V limit, friction, Ts = 1 ms with the one-sample delay, 2048-count encoders, 1e-3 rad
angle noise), each training case on 2 rig draws (friction spread 20 %, a sensor-noise seed per
draw). Then measures the objective's own noise: the training loss of the starting and of the
tuned gains under ``REPEATS`` other rig draws (friction and noise seeds), and the held-out mean J under ``REPEATS`` noise
seeds never used in training (paired by seed; means over the cases each stabilizes). Tuning
beats noise when the mean paired improvement exceeds twice its standard error and the tuned
gains lose no held-out case on any seed. Writes experiments/results/tune_global_qube_*
and experiments/results/tune_global_qube_noise.json.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from experiments.qube_servo2_tune import ALL_PARTS, SETTINGS as QUBE
from experiments.tune_global import SEARCH
from furuta_jax.tuning.experiment import RESULTS, run_experiment

REPEATS = 6
"""Noise seeds of each repeat evaluation."""
SETTINGS = {**QUBE, **ALL_PARTS, "tune": ["ndo_smc"], "space": "design", "search": SEARCH, "starts": 12, "sigma": 0.5,
            "steps": 40, "tol": 1e-3, "window": 8, "patience": 8, "max_rollouts": 3000, "train_cases": 6,
            "heldout_cases": 12, "rig_draws": 2, "friction_spread": 0.2, "noise_seeds": True, "learning_rate": 0.05}


def _paired(a, b):
    d = np.asarray(a) - np.asarray(b)
    se = float(np.std(d, ddof=1) / np.sqrt(len(d)))
    return {"mean_improvement": float(np.mean(d)), "standard_error": se, "beats_noise": bool(np.mean(d) > 2 * se)}


def measure_noise(settings) -> dict:
    """Repeat evaluations of the starting and the tuned gains under other noise seeds (see the module)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from furuta_jax.output.io import read_json
    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.loop import build_problem, tuned_controller
    from furuta_jax.tuning.objective import objective_value
    from furuta_jax.tuning.parametrization import to_unconstrained
    from furuta_jax.tuning.report import evaluate_controller

    cfg = TuneConfig.from_dict(settings)
    param = cfg.parametrization()
    tuned_file = read_json(RESULTS / "tune_global_qube_tuned.json", "tuned.json")
    best = tuned_file["history"]["best_values"]
    train, heldout = cfg.case_sets()
    theta = {"start": to_unconstrained(cfg.start_values(), param), "tuned": to_unconstrained({**cfg.start_values(), **best}, param)}
    out = {"repeats": REPEATS, "train_loss": {k: [] for k in theta}, "heldout_mean_J": {k: [] for k in theta},
           "heldout_stabilized": {k: [] for k in theta}}
    for r in range(REPEATS):
        c = TuneConfig.from_dict({**cfg.as_dict(), "train_seed": 1000 + r})
        problem = build_problem(c, train)  # the same training cases on other rig draws (friction, noise seeds)
        held_cfg = TuneConfig.from_dict({**cfg.as_dict(), "rig_draws": 0, "noise_seeds": False, "friction_spread": 0.0,
                                         "noise_seed": 100 + r})  # held-out: other sensor-noise seeds
        for k, t in theta.items():
            out["train_loss"][k].append(float(objective_value(t, problem, param)[0]))
            ctrl = tuned_controller(c, param, problem.base, jnp.asarray(t))
            recs = evaluate_controller(ctrl, heldout, held_cfg.sim_config(), c.weights, c.nominal())
            ok = [x["J"] for x in recs if x["status"] == "stabilized"]
            out["heldout_mean_J"][k].append(float(np.mean(ok)) if ok else None)
            out["heldout_stabilized"][k].append(len(ok))
    return verdict(out)


def verdict(out: dict) -> dict:
    """The noise summary of the repeat evaluations in ``out``: the spread of each loss over the seeds, the
    paired improvements, and ``tuning_beats_noise``: the held-out improvement exceeds twice its standard
    error and the tuned gains lose no held-out case on any seed the starting gains stabilize."""
    out["train_noise_std"] = {k: float(np.std(v, ddof=1)) for k, v in out["train_loss"].items()}
    out["train"] = _paired(out["train_loss"]["start"], out["train_loss"]["tuned"])
    if all(v is not None for v in out["heldout_mean_J"]["start"] + out["heldout_mean_J"]["tuned"]):
        out["heldout"] = _paired(out["heldout_mean_J"]["start"], out["heldout_mean_J"]["tuned"])
    lost = [a - b for a, b in zip(out["heldout_stabilized"]["start"], out["heldout_stabilized"]["tuned"])]
    out["heldout_lost_per_seed"] = lost
    out["tuning_beats_noise"] = bool(out.get("heldout", {}).get("beats_noise") and max(lost) <= 0)
    return out


def main(argv) -> int:
    from furuta_jax.output.io import write_json

    t0 = time.perf_counter()
    rc = run_experiment("tune_global_qube", SETTINGS, argv)
    if rc:
        return rc
    tuned_s = time.perf_counter() - t0
    noise = measure_noise(SETTINGS)
    noise.update(tune_wall_s=round(tuned_s, 1), noise_wall_s=round(time.perf_counter() - t0 - tuned_s, 1),
                 command="python -m experiments.tune_global_qube")
    write_json(RESULTS / "tune_global_qube_noise.json", noise)
    print(f"train loss noise (std over {REPEATS} seeds): {noise['train_noise_std']}; paired improvement {noise['train']}; "
          f"held-out {noise.get('heldout')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

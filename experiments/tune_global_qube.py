"""Experiment: the QUBE-Servo 2 preset with every rig part on, tuned under rig draws, held out on other noise seeds.

    .venv/bin/python -m experiments.tune_global_qube
    .venv/bin/python -m experiments.tune_global_qube --chattering 2e-4 --out out/tune/qube_2e-4 --results out/qube_2e-4

Tunes the redesigned NDO-SMC's observer and switching gains (p1..p4, c1, c2, gamma; K stays the
preset's K_LQR) in the design coordinates with CMA-ES then Adam, every rig part on (DC motor
with its 10 V limit, friction, Ts = 1 ms with the one-sample delay, 2048-count encoders, 1e-3 rad
angle noise), each training case on 2 rig draws (friction spread 20 %, a sensor-noise seed per
draw); J = ITSE(phi1) + ITSE(phi2) + ``CHATTERING`` TV(u)/T. Then measures the objective's own
noise (``furuta_jax.tuning.noise``): the training loss of the starting and of the tuned gains under
``REPEATS`` other rig draws (friction and noise seeds), and the 12 held-out cases under ``REPEATS``
sensor-noise seeds never used in training, paired by seed (per-seed means over the cases both
gain sets stabilize). Tuning beats the noise when the mean paired improvement of the held-out J
exceeds twice its standard error and the tuned gains lose no held-out case on any seed. Writes
experiments/results/tune_global_qube_{tuned.json,comparison.md,loss.png,noise.json} (``--results``: elsewhere;
``--chattering W``: another weight of TV(u)/T, as in the table of docs/tuning.md).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from experiments.qube_servo2_tune import ALL_PARTS, SETTINGS as QUBE
from experiments.tune_global import SEARCH
from furuta_jax.tuning.experiment import RESULTS, run_experiment
from furuta_jax.tuning.noise import heldout_verdict, paired_improvement

REPEATS = 12
"""Noise seeds (and rig draws) of each repeat evaluation."""
CHATTERING = 1e-3
"""Weight of the chattering TV(u)/T (N m/s) in J: with ITSE alone (``--chattering 0``) the search raised the
switching gain c1 (15 -> 43) and TV(u)/T (21 -> 37 N m/s) until the velocity ripple left the settle box (0.5 rad/s)
at the end of some runs on unseen noise seeds (held-out cases lost on 4 of 12 seeds); at this weight 13 N m/s
more ripple costs about 12 % of J."""
SETTINGS = {**QUBE, **ALL_PARTS, "tune": ["ndo_smc"], "space": "design", "search": SEARCH, "starts": 12, "sigma": 0.5,
            "steps": 40, "tol": 1e-3, "window": 8, "patience": 8, "max_rollouts": 3000, "train_cases": 6,
            "heldout_cases": 12, "rig_draws": 2, "friction_spread": 0.2, "noise_seeds": True, "learning_rate": 0.05,
            "weights": {"phi1": 1.0, "phi2": 1.0, "chattering": CHATTERING}}


def measure_noise(settings, repeats: int = REPEATS, results: Path = RESULTS) -> dict:
    """Repeat evaluations of the starting and the tuned gains under other noise seeds (see the module).

    Per seed r: the training loss under rig draws of seed 1000 + r, and every held-out case (nominal
    friction) with sensor-noise seed 100 + r: its status, J and ITSE(phi1) + ITSE(phi2)."""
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
    best = read_json(Path(results) / "tune_global_qube_tuned.json", "tuned.json")["history"]["best_values"]
    train, heldout = cfg.case_sets()
    theta = {"start": to_unconstrained(cfg.start_values(), param), "tuned": to_unconstrained({**cfg.start_values(), **best}, param)}
    out = {"repeats": repeats, "train_loss": {k: [] for k in theta}, "heldout": {k: [] for k in theta}}
    for r in range(repeats):
        c = TuneConfig.from_dict({**cfg.as_dict(), "train_seed": 1000 + r})
        problem = build_problem(c, train)  # the same training cases on other rig draws (friction, noise seeds)
        held_cfg = TuneConfig.from_dict({**cfg.as_dict(), "rig_draws": 0, "noise_seeds": False, "friction_spread": 0.0,
                                         "noise_seed": 100 + r})  # held-out: other sensor-noise seeds
        for k, t in theta.items():
            out["train_loss"][k].append(float(objective_value(t, problem, param)[0]))
            ctrl = tuned_controller(c, param, problem.base, jnp.asarray(t))
            recs = evaluate_controller(ctrl, heldout, held_cfg.sim_config(), c.weights, c.nominal())
            out["heldout"][k].append([{"status": x["status"], "J": x["J"], "itse": x["itse_phi1"] + x["itse_phi2"]}
                                      for x in recs])
    return verdict(out)


def verdict(out: dict) -> dict:
    """``out`` with the noise summary of its repeat evaluations (``tuning.noise``): the spread of the training
    loss over the seeds and its paired improvement; the held-out paired improvements of J and of ITSE (per-seed
    means over the cases both gains stabilize), the cases lost per seed, and ``tuning_beats_noise``."""
    out["train_noise_std"] = {k: float(np.std(v, ddof=1)) for k, v in out["train_loss"].items()}
    out["train"] = paired_improvement(out["train_loss"]["start"], out["train_loss"]["tuned"])
    held = heldout_verdict(out["heldout"]["start"], out["heldout"]["tuned"], keys=("J", "itse"))
    out.update(heldout_means=held["means"], heldout_J=held["improvement"]["J"], heldout_itse=held["improvement"]["itse"],
               heldout_lost_per_seed=held["lost_per_seed"], heldout_failed_per_seed=held["failed_per_seed"],
               tuning_beats_noise=held["beats_noise"])
    return out


def main(argv, settings=SETTINGS) -> int:
    import os

    from furuta_jax.output.io import write_json

    argv, command = list(argv), " ".join(["python -m experiments.tune_global_qube", *argv])
    if "--chattering" in argv[:-1]:  # another weight of TV(u)/T in J (the trade-off in docs/tuning.md)
        i = argv.index("--chattering")
        settings = {**settings, "weights": {**settings["weights"], "chattering": float(argv[i + 1])}}
        del argv[i:i + 2]
    results = Path(argv[argv.index("--results") + 1]) if "--results" in argv[:-1] else RESULTS
    load_start, t0 = [round(x, 2) for x in os.getloadavg()], time.perf_counter()
    rc = run_experiment("tune_global_qube", settings, argv)
    if rc:
        return rc
    tuned_s = time.perf_counter() - t0
    noise = measure_noise(settings, results=results)
    noise.update(tune_wall_s=round(tuned_s, 1), noise_wall_s=round(time.perf_counter() - t0 - tuned_s, 1),
                 load_average_start=load_start, load_average_end=[round(x, 2) for x in os.getloadavg()],
                 command=command)
    write_json(results / "tune_global_qube_noise.json", noise)
    print(f"train loss noise (std over {REPEATS} seeds): {noise['train_noise_std']}; paired improvement {noise['train']}; "
          f"held-out J {noise['heldout_J']}, ITSE {noise['heldout_itse']}; lost per seed {noise['heldout_lost_per_seed']}; "
          f"beats the noise: {noise['tuning_beats_noise']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Tune the redesigned NDO-SMC's observer and switching gains (p1..p4, c1, c2, gamma) on the
QUBE-Servo 2 preset; K stays the preset's K_LQR.

    python -m experiments.qube_servo2_tune              # smooth rig model, chattering weighted
    python -m experiments.qube_servo2_tune --itse-only  # the same, ITSE only
    python -m experiments.qube_servo2_tune --all-parts  # every rig part on, ITSE only

Default (``qube_servo2``): the rig model without its non-smooth sensor parts: DC motor with the
10 V limit, viscous friction, Ts = 1 ms with a one-sample delay, filtered velocities, but
no angle noise and encoders of 2^30 counts per revolution (no quantization to speak of);
objective ITSE(phi1) + ITSE(phi2) + 0.01 chattering (N m/s). With ITSE alone
(``--itse-only``, ``qube_servo2_itse``) the tuner raises the gains into a chattering limit
cycle (TV(u)/T from 0.013 to 4.5 N m/s) that ends most runs outside the settle box.
With every rig part on (``--all-parts``, ``qube_servo2_allparts``: 2048-count encoders and
1e-3 rad noise added) the objective is not a smooth function of the gains: the same gains
perturbed at 1e-15 (the round trip through the optimiser's log-gain parameters) change a
case's ITSE by a few per cent, and the tuner follows that noise (docs/presets.md). Compare
the result on held-out cases with every part on with ``furuta-jax evaluate`` (docs/presets.md).

Cases are sized for the rig (its torque is 0.05 N m): |phi1(0)| <= 0.5 rad,
|phi2(0)| <= 0.25 rad, rates <= 0.5 rad/s, the paper's parameter variations in both
directions around the preset's plant, the paper's disturbance sinusoids; the paper's IC-(1)
and IC-(2) (|phi2| up to 1.1 rad) are left out: no gain set catches them with 0.05 N m.
Writes experiments/results/qube_servo2[_allparts]_{tuned.json,comparison.md,loss.png} (run files
in out/tune/qube_servo2[_allparts]/); docs/presets.md reports the numbers.
"""

import sys

from furuta_jax.tuning.experiment import run_experiment

SMOOTH = {"encoder_counts": 2**30, "noise_std": 0.0}
ALL_PARTS = {"noise_std": 1e-3, "noise_seed": 0}
SETTINGS = {
    "preset": "qube_servo2",
    "delay": True,
    "tune": ["p1", "p2", "p3", "p4", "c1", "c2", "gamma"],
    "optimizer": "adam",
    "learning_rate": 0.05,
    "steps": 30,
    "checkpoint_every": 5,
    "train_cases": 8,
    "heldout_cases": 12,
    "include_paper_cases": False,
    "cases": {"phi1_max": 0.5, "phi2_max": 0.25, "rate_max": 0.5},
    "train_seed": 0,
    "heldout_seed": 1,
    "t_final": 10.0,
    "dt": 1e-3,
    "solver": "lawson_rk4",
    "map_grid": 0,
}

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--all-parts" in argv:
        name, extra, flag = "qube_servo2_allparts", ALL_PARTS, " --all-parts"
    elif "--itse-only" in argv:
        name, extra, flag = "qube_servo2_itse", SMOOTH, " --itse-only"
    else:
        name, extra, flag = "qube_servo2", {**SMOOTH, "weights": {"phi1": 1.0, "phi2": 1.0, "chattering": 0.01}}, ""
    argv = [a for a in argv if a not in ("--all-parts", "--itse-only")]
    sys.exit(run_experiment(name, {**SETTINGS, **extra}, argv, runs_as="python -m experiments.qube_servo2_tune" + flag))

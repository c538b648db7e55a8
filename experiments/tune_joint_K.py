"""Experiment 2: tune the sliding surface K jointly with p1..p4, c1, c2, gamma, starting
from K_LQR of the paper's Q and R (and the paper's other gains).

    .venv/bin/python -m experiments.tune_joint_K
    .venv/bin/python -m experiments.tune_joint_K --u-max 2     # at a 2 N m torque budget (effort weight on)

Writes experiments/results/tune_joint_K_{tuned.json,comparison.md,loss.png}. The comparison
reports where K goes relative to the printed K and to K_LQR (distance, sliding-mode poles)
and whether the tuned gains beat both on the held-out cases.
"""

import sys

from furuta_jax.tuning.experiment import experiment_settings, run_experiment

SETTINGS = experiment_settings(tune=["p1", "p2", "p3", "p4", "c1", "c2", "gamma", "K1", "K2", "K3", "K4"], K="lqr")

if __name__ == "__main__":
    sys.exit(run_experiment("tune_joint_K", SETTINGS, sys.argv[1:]))

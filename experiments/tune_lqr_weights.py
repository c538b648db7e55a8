"""Experiment 3: tune the LQR weights (diagonal Q and R) through the differentiable
``furuta_jax.lqr``, K = K_LQR(A, B, Q, R) as the sliding surface, jointly with p1..p4,
c1, c2, gamma; start: the paper's Q = 1e-2 diag(10, 0.1, 1, 0.5), R = 12.

    .venv/bin/python -m experiments.tune_lqr_weights
    .venv/bin/python -m experiments.tune_lqr_weights --u-max 2     # at a 2 N m torque budget (effort weight on)

Writes experiments/results/tune_lqr_weights_{tuned.json,comparison.md,loss.png}; the
tuned Q, R are in tuned.json's history.lqr_weights. Only Q / R matters for K.
"""

import sys

from furuta_jax.tuning.experiment import experiment_settings, run_experiment

SETTINGS = experiment_settings(tune=["p1", "p2", "p3", "p4", "c1", "c2", "gamma", "q1", "q2", "q3", "q4", "r"],
                               K="lqr", learning_rate=0.1)

if __name__ == "__main__":
    sys.exit(run_experiment("tune_lqr_weights", SETTINGS, sys.argv[1:]))

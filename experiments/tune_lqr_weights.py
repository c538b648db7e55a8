"""Experiment 3: tune the LQR weights (diagonal Q and R) through the differentiable
``furuta_jax.lqr``, K = K_LQR(A, B, Q, R) as the sliding surface, jointly with p1..p4,
c1, c2, gamma; start: the paper's Q = 1e-2 diag(10, 0.1, 1, 0.5), R = 12.

    .venv/bin/python experiments/tune_lqr_weights.py

Writes experiments/results/tune_lqr_weights_{tuned.json,comparison.md,loss.png}; the
tuned Q, R are in tuned.json's history.lqr_weights. Only Q / R matters for K.
"""

import sys

from tuning.experiment import run_experiment

SETTINGS = {
    "tune": ["p1", "p2", "p3", "p4", "c1", "c2", "gamma", "q1", "q2", "q3", "q4", "r"],
    "K": "lqr",
    "optimizer": "adam",
    "learning_rate": 0.1,
    "steps": 40,
    "checkpoint_every": 5,
    "train_cases": 12,
    "heldout_cases": 16,
    "hard_train_cases": 6,
    "hard_heldout_cases": 8,
    "train_seed": 0,
    "heldout_seed": 1,
    "t_final": 20.0,
    "dt": 1e-3,
    "solver": "lawson_rk4",
    "map_grid": 16,
    "reference_check": True,
}

if __name__ == "__main__":
    sys.exit(run_experiment("tune_lqr_weights", SETTINGS, sys.argv[1:]))

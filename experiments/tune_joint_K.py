"""Experiment 2: tune the sliding surface K jointly with p1..p4, c1, c2, gamma, starting
from K_LQR of the paper's Q and R (and the paper's other gains).

    .venv/bin/python experiments/tune_joint_K.py

Writes experiments/results/tune_joint_K_{tuned.json,comparison.md,loss.png}. The comparison
reports where K goes relative to the printed K and to K_LQR (distance, sliding-mode poles)
and whether the tuned gains beat both on the held-out cases.
"""

import sys

from tuning.experiment import run_experiment

SETTINGS = {
    "tune": ["p1", "p2", "p3", "p4", "c1", "c2", "gamma", "K1", "K2", "K3", "K4"],
    "K": "lqr",
    "optimizer": "adam",
    "learning_rate": 0.05,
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
    sys.exit(run_experiment("tune_joint_K", SETTINGS, sys.argv[1:]))

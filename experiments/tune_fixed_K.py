"""Experiment 1: tune the observer and switching gains (p1..p4, c1, c2, gamma) with the
sliding surface fixed to the paper's printed K.

    .venv/bin/python experiments/tune_fixed_K.py

Writes experiments/results/tune_fixed_K_{tuned.json,comparison.md,loss.png} (run files in
out/tune/tune_fixed_K/). With K fixed, the motion on the surface K z = 0 is fixed too, so
only the reaching phase and the disturbance compensation can improve (see docs/tuning.md).
"""

import sys

from tuning.experiment import run_experiment

SETTINGS = {
    "tune": ["p1", "p2", "p3", "p4", "c1", "c2", "gamma"],
    "K": "printed",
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
    sys.exit(run_experiment("tune_fixed_K", SETTINGS, sys.argv[1:]))

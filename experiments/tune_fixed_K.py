"""Experiment 1: tune the observer and switching gains (p1..p4, c1, c2, gamma) with the
sliding surface fixed to the paper's printed K.

    .venv/bin/python -m experiments.tune_fixed_K
    .venv/bin/python -m experiments.tune_fixed_K --u-max 2     # at a 2 N m torque budget (effort weight on)

Writes experiments/results/tune_fixed_K_{tuned.json,comparison.md,loss.png} (run files in
out/tune/tune_fixed_K/). With K fixed, the motion on the surface K z = 0 is fixed too, so
only the reaching phase and the disturbance compensation can improve (see docs/tuning.md).
"""

import sys

from furuta_jax.tuning.experiment import experiment_settings, run_experiment

SETTINGS = experiment_settings(tune=["p1", "p2", "p3", "p4", "c1", "c2", "gamma"], K="printed")

if __name__ == "__main__":
    sys.exit(run_experiment("tune_fixed_K", SETTINGS, sys.argv[1:]))

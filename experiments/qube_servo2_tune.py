"""Tune the redesigned NDO-SMC's observer and switching gains (p1..p4, c1, c2, gamma) on the
QUBE-Servo 2 preset with every rig part on: DC motor with the 10 V limit, viscous friction,
2048-count encoders, Ts = 1 ms with a one-sample delay, 1e-3 rad angle noise (seed 0),
filtered velocities; K stays the preset's K_LQR.

    PYTHONPATH=. python experiments/qube_servo2_tune.py

Cases are sized for the rig (its torque is 0.05 N m): |phi1(0)| <= 0.5 rad,
|phi2(0)| <= 0.25 rad, rates <= 0.5 rad/s, the paper's parameter variations in both
directions around the preset's plant, the paper's disturbance sinusoids; the paper's IC-(1)
and IC-(2) (|phi2| up to 1.1 rad) are left out: no gain set catches them with 0.05 N m.
Writes experiments/results/qube_servo2_{tuned.json,comparison.md,loss.png} (run files in
out/tune/qube_servo2/); docs/presets.md reports the numbers.
"""

import sys

from tuning.experiment import run_experiment

SETTINGS = {
    "preset": "qube_servo2",
    "delay": True,
    "noise_std": 1e-3,
    "noise_seed": 0,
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
    sys.exit(run_experiment("qube_servo2", SETTINGS, sys.argv[1:]))

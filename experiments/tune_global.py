"""Experiment: global search in the design coordinates, 11 gains (p1..p4, c1, c2, gamma, K), to its stopping rule.

    .venv/bin/python -m experiments.tune_global              # unlimited torque
    .venv/bin/python -m experiments.tune_global --u-max 2    # at a 2 N m budget: effort weight, budget classification

The search (``SEARCH``, the winner of ``experiments/search_compare.py``) starts from the
paper's gains (printed K) in the design coordinates (observer poles, sliding-motion poles,
log c1, c2, logit gamma) and stops when the best loss has improved by less than 0.1 % over
8 steps, after 8 steps without a new best, or at the budget of 3600 rollouts (80 % of it
to CMA-ES, 30 generations of 12 x 10 cases). With ``--u-max`` the
training cases are classified first (``classify``): those no candidate recovers at the limit
are reported with the torque they need and left out of the loss, and the settings of ``BUDGET``
replace these: an edge group the limit can still hold instead of the cases around IC-(2), 64
held-out cases, CMA-ES alone at dt = 2.5e-4 s for up to 200 generations, stopping when the best loss
gained less than 0.1 % over 40 generations or none in 40 (the candidates kept to the step-size
rule of that dt, ``tuning.steprule``; docs/tuning.md). Writes
experiments/results/tune_global[_umax2]_{tuned.json,comparison.md,loss.png}.
"""

import sys

from furuta_jax.tuning.experiment import experiment_settings, run_experiment

SEARCH = "cmaes+adam"
"""The default search (experiments/search_compare.py)."""
SETTINGS = experiment_settings(
    tune=["ndo_smc", "K"], K="printed", space="design", search=SEARCH, starts=12, sigma=1.0, learning_rate=0.1,
    steps=60, tol=1e-3, window=8, patience=8, max_rollouts=3600, train_cases=10, heldout_cases=16,
    hard_train_cases=4, hard_heldout_cases=4, t_final=10.0, map_grid=0, reference_check=False, classify=True)
EDGE = {"phi1_min": 0.0, "phi1_max": 3.141592653589793, "phi2_min": 0.7, "phi2_max": 0.95, "rate_max": 0.5,
        "stratified": True}
"""The hard group at a torque budget: the edge of what 2 N m holds (the paper's gains stabilize |phi2(0)|
up to about 0.92 rad there, most of this band), not the corner around IC-(2) that no gains recover at 2 N m."""
BUDGET = {"hard_cases": EDGE, "hard_train_cases": 16, "heldout_cases": 48, "hard_heldout_cases": 16, "search": "cmaes",
          "steps": 200, "max_rollouts": 48000, "patience": 40, "window": 40, "weights": {"effort": 0.1},
          "dt": 2.5e-4}
"""Settings of a run with ``--u-max``: edge cases in training (those a candidate recovers stay in the
loss, so losing one costs its failure penalty), a larger held-out set (64 cases) to count the lost ones,
and dt = 2.5e-4 s: the best gains at 2 N m sit on the step-size rule's bound (c2 ~ 1400 at 5e-4 s,
~2900 here), and the held-out ITSE ratio was 0.109 at 1e-3 s, 0.104 at 5e-4 s and 0.103 here."""

if __name__ == "__main__":
    sys.exit(run_experiment("tune_global", SETTINGS, sys.argv[1:], budget=BUDGET))

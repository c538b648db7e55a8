"""Experiments: one command each, reported in the documentation (docs/) with their results in experiments/results/."""

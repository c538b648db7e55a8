"""Simulation: the closed-loop right-hand side, the time loops (continuous and sampled), results,
metrics, the step checks and the ``simulate`` / ``rollout`` API.
"""

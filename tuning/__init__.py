"""Gradient-based tuning of the NDO-SMC gains (see issue: tuning with optax). Placeholder until it lands."""

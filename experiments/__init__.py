"""Experiments: one command each, reported in the README."""

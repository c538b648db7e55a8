"""Shared fixtures: float64 everywhere, one plant and config objects reused across files
so jit caches are shared (same static config -> no recompilation)."""

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import furuta_jax as fj  # noqa: E402

SHORT = fj.SimConfig(t_final=0.5)
"""Short RK4-reference horizon for unit tests (10 000 steps)."""


@pytest.fixture(scope="session")
def nominal():
    return fj.FurutaParams.paper()


@pytest.fixture(scope="session")
def varied(nominal):
    return nominal.scaled(fj.PAPER_VARIATION)


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(20181)

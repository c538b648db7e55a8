"""The region surrogate (``tuning.region``): the smooth 'caught' margin and the band around a map edge."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.tuning.region import CAUGHT_MISS, band_around_edge, caught

CRIT = fj.StatusCriteria()


def test_caught_is_near_one_in_the_box_near_zero_when_fallen_and_half_at_the_edge(check_central_difference):
    box = np.array([CRIT.settle_phi1, CRIT.settle_rate, CRIT.settle_phi2, CRIT.settle_rate])
    inside = np.zeros(4)
    edge = box * math.sqrt(CAUGHT_MISS / 4)  # |z / z_settle|^2 = CAUGHT_MISS
    fallen = np.array([0.3, 2.0, math.pi / 2, 5.0])
    c = np.asarray(caught(jnp.asarray(np.stack([inside, edge, fallen, np.full(4, np.nan)])), CRIT))
    assert c[0] == pytest.approx(1 / (1 + math.exp(-math.log1p(CAUGHT_MISS))), rel=1e-12)  # log(1+c) / tau above 0
    assert c[1] == pytest.approx(0.5, abs=1e-12)
    assert c[2] < 0.01 and c[3] < 1e-3 and np.all((c > 0) & (c < 1))
    # smaller final deviation -> more caught, and the gradient matches central differences
    z = jnp.asarray(np.array([0.05, 0.3, 0.04, 0.2]))
    g = np.asarray(jax.grad(lambda z: caught(z[None], CRIT)[0])(z))
    # steps 1e-3 of the settle box (0.05 rad, 0.5 rad/s), the scale on which caught varies
    check_central_difference(g, jax.jit(lambda z: caught(z[None], CRIT)[0]), z, 1e-3 * box)
    assert np.all(g < 0)  # every positive component of the end state lowers it


def test_band_lies_on_the_edge_of_the_labelled_grid():
    nx = ny = 10
    x, y = np.meshgrid(np.linspace(-1, 1, nx), np.linspace(-5, 5, ny))
    ics = np.zeros((nx * ny, 4))
    ics[:, 2], ics[:, 3] = x.ravel(), y.ravel()
    ok = (x.ravel() ** 2 + (y.ravel() / 5) ** 2) < 0.5  # a disc of stabilized points
    band = band_around_edge(ics, ok, (nx, ny), 40, seed=3, jitter=0.0)
    assert band.shape == (40, 4)
    r = np.sqrt(band[:, 2] ** 2 + (band[:, 3] / 5) ** 2)
    assert np.all(np.abs(r - math.sqrt(0.5)) < 0.35)  # within about a cell of the circle r^2 = 0.5
    jittered = band_around_edge(ics, ok, (nx, ny), 40, seed=3, jitter=0.5)
    assert np.all(np.abs(jittered[:, 2] - band[:, 2]) <= 0.5 * 2 / 9 + 1e-12) and not np.allclose(jittered, band)
    with pytest.raises(ValueError, match="no edge"):
        band_around_edge(ics, np.ones(nx * ny, bool), (nx, ny), 5)

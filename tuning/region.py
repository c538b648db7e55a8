"""A differentiable surrogate of the stabilized region, to tune for a larger catch region.

The stabilized fraction of a map is a count of 0/1 labels: flat almost everywhere, no
gradient. The surrogate replaces each label by a smooth margin of the state where the run
stopped (``SimResult.final_z``: the final state, or the frozen one at a divergence event):

    caught_i = sigmoid((log(1 + c) - log(1 + |z_end,i / z_settle|^2)) / tau)

(``z_settle``: the settle box of the run's ``StatusCriteria``; c = ``CAUGHT_MISS``, tau =
``SHARPNESS``), close to 1 for a run that ends in the box and close to 0 for one that falls
(a fallen pendulum ends at |phi2| = pi/2, |z / z_settle|^2 ~ 1e3). Its mean over a *band* of
initial states sampled around the edge of the region (where the labels can flip) is the
surrogate area: :func:`band_around_edge` picks the band from a coarse labelled grid,
:func:`region_term` evaluates it (traceable, differentiable in the gains).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.sim.simulation import SimConfig, rollout_batch

__all__ = ["CAUGHT_MISS", "SHARPNESS", "caught", "region_term", "band_around_edge"]

CAUGHT_MISS = 1.0
"""|z_end / z_settle|^2 at which caught = 1/2 (the edge of the settle box)."""
SHARPNESS = 1.0
"""tau of the sigmoid, in units of log(1 + |z / z_settle|^2)."""


def caught(final_z, criteria, c: float = CAUGHT_MISS, tau: float = SHARPNESS):
    """Smooth 'ended in the settle box' (N,) in (0, 1) of final states (N, 4) (rad, rad/s)."""
    box = jnp.stack([criteria.settle_phi1, criteria.settle_rate, criteria.settle_phi2, criteria.settle_rate])
    z = jnp.where(jnp.isfinite(final_z), final_z, 1e3 * box)  # non-finite: far outside
    miss = jnp.sum((z / box) ** 2, axis=-1)
    return jax.nn.sigmoid((math.log1p(c) - jnp.log1p(miss)) / tau)


def region_term(controller, params, z0, config: SimConfig, disturbance: float = 1.0):
    """Surrogate area: mean caught over the band z0 (N, 4) on the plant(s) ``params`` (fields scalars or (N,)),
    the paper's disturbances scaled by ``disturbance`` (traceable); and the per-point caught values (N,)."""
    final = rollout_batch(controller, params, z0, config, disturbance).final_z
    c = caught(final, config.criteria)
    return jnp.mean(c), c


def band_around_edge(ics, stabilized, grid: tuple[int, int], n: int, seed: int = 0, jitter: float = 0.5):
    """n initial states (n, 4) near the edge of a labelled grid: the points with a neighbour of the other label
    (4-neighbourhood), sampled with replacement and moved by up to ``jitter`` grid cells along each axis.

    Args: ics (nx ny, 4) grid points (x fastest, as ``furuta_jax.maps.MapSpec.initial_conditions``),
    stabilized (nx ny,) bools, grid (nx, ny).
    """
    nx, ny = grid
    ok = np.asarray(stabilized, bool).reshape(ny, nx)
    ics = np.asarray(ics, float)
    edge = np.zeros_like(ok)
    edge[:, 1:] |= ok[:, 1:] != ok[:, :-1]
    edge[:, :-1] |= ok[:, 1:] != ok[:, :-1]
    edge[1:, :] |= ok[1:, :] != ok[:-1, :]
    edge[:-1, :] |= ok[1:, :] != ok[:-1, :]
    idx = np.flatnonzero(edge.ravel())
    if idx.size == 0:
        raise ValueError("the grid has no edge (every point has the same label); widen the ranges")
    rng = np.random.default_rng(seed)
    pick = rng.choice(idx, size=n, replace=idx.size < n)
    step = np.abs(ics[min(1, len(ics) - 1)] - ics[0]) + np.abs(ics[min(nx, len(ics) - 1)] - ics[0])
    return ics[pick] + rng.uniform(-jitter, jitter, size=(n, 4)) * step

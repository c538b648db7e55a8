"""The stabilized region as a tuning target: the map's own count, and smooth surrogates of it.

**The map's objective** (:func:`map_problem`, :func:`map_region`): the very runs ``furuta-jax map``
makes for a :class:`~furuta_jax.maps.MapSpec` (its grid, plant, disturbances, horizon, step, rig and
the controller's status rules, from :func:`furuta_jax.maps.compute.prepare`), for a population of
candidate gains in one batch. Its hard part is the map's count of ``stabilized`` points, exactly;
its smooth part, :func:`region_margin`, credits each point in [0, 1]: 1 where it is stabilized, the
``caught`` margin below where the run had no event but ended outside the settle box
(``unsettled``: it may be converging), and after an event half the fraction of the horizon it
lasted (a fall that comes later is nearer to a catch). Tune on a coarse grid of the map you
want to grow: raising the count raises the map's.

**The band surrogate** (:func:`region_term`, differentiable in the gains), kept for gradient
tuning:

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

from typing import Any, NamedTuple

from furuta_jax.sim.simulation import STABILIZED, UNSETTLED, SimConfig, rollout_batch

__all__ = ["CAUGHT_MISS", "SHARPNESS", "caught", "region_term", "band_around_edge", "MapProblem", "map_problem",
           "map_region", "region_margin", "population_axes", "replace_fields", "field_value"]

CAUGHT_MISS = 1.0
"""|z_end / z_settle|^2 at which caught = 1/2 (the edge of the settle box)."""
SHARPNESS = 1.0
"""tau of the sigmoid, in units of log(1 + |z / z_settle|^2)."""


def caught(final_z, criteria, c: float = CAUGHT_MISS, tau: float = SHARPNESS):
    """Smooth 'ended in the settle box' (N,) in (0, 1) of final states (N, 4) (rad, rad/s); phi2 wrapped
    where the criteria wrap it (a swing-up)."""
    box = jnp.stack([criteria.settle_phi1, criteria.settle_rate, criteria.settle_phi2, criteria.settle_rate])
    if criteria.wrap_phi2:
        final_z = final_z.at[..., 2].set(jnp.pi - jnp.mod(jnp.pi - final_z[..., 2], 2.0 * jnp.pi))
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


class MapProblem(NamedTuple):
    """The runs of one map: controller (the spec's, a template for candidates), params (the map's plant,
    scalar fields), config (its :class:`SimConfig`, status rules included), ics (N, 4) (rad, rad/s),
    grid (nx, ny)."""

    controller: Any
    params: Any
    config: SimConfig
    ics: np.ndarray
    grid: tuple[int, int]


def map_problem(spec) -> MapProblem:
    """The runs ``furuta-jax map`` makes for ``spec`` (a :class:`~furuta_jax.maps.MapSpec` without
    parameter draws; its first controller), from the map's own :func:`~furuta_jax.maps.compute.prepare`."""
    from furuta_jax.maps.compute import prepare

    spec = spec.resolved()
    if spec.param_samples:
        raise ValueError("map_problem: the spec must have no parameter draws (param_samples=None)")
    prep = prepare(spec, spec.controller_names()[0])
    params = jax.tree_util.tree_map(lambda a: np.asarray(a)[0], prep.params)
    return MapProblem(prep.controller, params, prep.config, prep.ics, spec.grid_shape)


def field_value(controller, name: str):
    """The value of field ``name`` of ``controller``; a dotted name reaches into a part (``"balance.K"``)."""
    for part in name.split("."):
        controller = getattr(controller, part)
    return controller


def replace_fields(controller, values):
    """``controller`` with fields replaced without the range checks (values may be batched or traced);
    dotted names (``"balance.K"``) replace a part's field."""
    from furuta_jax._internal.pytree import replace_unchecked

    own = {k: v for k, v in values.items() if "." not in k}
    parts: dict[str, dict] = {}
    for k, v in values.items():
        if "." in k:
            head, rest = k.split(".", 1)
            parts.setdefault(head, {})[rest] = v
    own.update({head: replace_fields(getattr(controller, head), sub) for head, sub in parts.items()})
    return replace_unchecked(controller, **own)


def population_axes(controller, fields):
    """The ``controller_axes`` of a population whose ``fields`` (names, dotted for a part's) are batched along axis 0."""
    axes = jax.tree_util.tree_map(lambda _: None, controller)
    return replace_fields(axes, {f: 0 for f in fields})


def map_region(problem: MapProblem, population=None, fields=(), config: SimConfig | None = None):
    """Every map point for every candidate: one batch of P x N runs (traceable).

    Args:
        problem: :func:`map_problem`. population: a controller whose ``fields`` (names; dotted for a
            part's, ``"balance.K"``) have a leading axis P (``None``: the problem's controller, P = 1).
        config: replaces the map's settings (e.g. with ``save_every`` for trajectories; the status
            rules stay the controller's).
    Returns: the :class:`~furuta_jax.sim.result.SimResult` with leading axes (P, N).
    """
    config = problem.config if config is None else config
    ics = jnp.asarray(problem.ics)
    n = ics.shape[0]
    if population is None:
        res = rollout_batch(problem.controller, problem.params, ics, config)
        return jax.tree_util.tree_map(lambda a: a[None], res)
    p = int(np.shape(field_value(population, fields[0]))[0])
    lanes = replace_fields(population, {f: jnp.repeat(jnp.asarray(field_value(population, f)), n, axis=0) for f in fields})
    res = rollout_batch(lanes, problem.params, jnp.tile(ics, (p, 1)), config, controller_axes=population_axes(lanes, fields))
    return jax.tree_util.tree_map(lambda a: a.reshape((p, n) + a.shape[1:]), res)


def region_margin(status, final_z, t_event, t_final, criteria):
    """Per point credit in [0, 1] (shape of ``status``): 1 stabilized, ``caught(final_z)`` unsettled, after an event
    (at ``t_event``, s) t_event / (2 t_final). Its sum is >= the map's stabilized count, and that count is
    the number of points credited 1."""
    soft = caught(final_z, criteria)
    lasted = 0.5 * jnp.clip(jnp.where(jnp.isfinite(t_event), t_event, 0.0) / t_final, 0.0, 1.0)
    return jnp.where(status == STABILIZED, 1.0, jnp.where(status == UNSETTLED, jnp.minimum(soft, 0.999), lasted))

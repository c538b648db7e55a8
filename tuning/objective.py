"""The tuning objective: a penalised mean (or CVaR, or smooth maximum) of ITSE over a batch of cases.

For case i (an initial condition, a plant-parameter draw and the disturbance switch)

    J_i = w_phi1 ITSE(phi1) + w_phi2 ITSE(phi2) + w_effort int u^2 dt + w_chattering TV(u) / T

and the objective is a reduction over cases (:mod:`tuning.reductions`: the mean by
default, the CVaR of the worst alpha fraction, or a smooth maximum) of

    loss_i = J_i                                           if case i is ``stabilized``
           = penalty (1 + log(1 + |z_end / z_settle|^2))   otherwise,

where z_end is the state where the run stopped (the frozen state at a divergence event,
or the final state when it did not settle) and z_settle is the settle box of
:class:`~furuta_jax.StatusCriteria`. A failed case thus costs more than any sensible
stabilized one, never leaks its truncated ITSE (which would reward falling early), and
still has a finite gradient that pulls the state at the failure towards the box (the
pendulum less fallen at the instant it fell). Every term is finite by construction
(non-finite values are replaced before they enter, so no NaN reaches the gradient).

The objective is jit-compiled once per (parametrization, gradient mode, batch shape,
static simulation settings); weights, cases, base gains and criteria are traced leaves,
so changing them does not recompile. :data:`TRACES` counts the traces.
"""

from __future__ import annotations

import collections
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.controllers import NdoSmc
from furuta_jax.model.params import FIELDS, FurutaParams
from furuta_jax.sim.simulation import STABILIZED, SimConfig, rollout, rollout_batch, validate_inputs
from furuta_jax.tuning.parametrization import Parametrization, build_controller
from furuta_jax.tuning.reductions import reduce_losses
from furuta_jax.tuning.rig_draws import RigDraws, apply_draw, delayed_config

__all__ = ["Weights", "Cases", "Problem", "Aux", "GRAD_MODES", "TRACES", "make_problem", "case_losses", "objective",
           "objective_value", "value_and_grad", "memory_estimate", "shard_cases"]

GRAD_MODES = ("reverse", "forward")
"""Gradient modes of :func:`value_and_grad`: reverse (back-propagation) or forward (one tangent per gain)."""
TRACES: collections.Counter = collections.Counter()
"""Number of times each jitted objective was traced (a compile per trace)."""


class Weights(NamedTuple):
    """Objective weights: ITSE of phi1 and phi2 (> 0), effort and chattering (>= 0), failure penalty (> 0),
    and the reduction over cases (``tuning.reductions``): its code (index into ``REDUCTIONS``: 0 mean,
    1 CVaR, 2 smooth max), the CVaR fraction alpha in (0, 1] and the smooth-max temperature (loss units)."""

    phi1: Any = 1.0
    phi2: Any = 1.0
    effort: Any = 0.0
    chattering: Any = 0.0
    penalty: Any = 1e4
    reduction: Any = 0.0
    alpha: Any = 1.0
    temperature: Any = 1.0


class Cases(NamedTuple):
    """A batch of N cases: plant parameters (fields (N,)), initial states (N, 4), disturbance_scale (N,) (0/1: the disturbance off/on),
    and per-case rig values (:class:`tuning.rig_draws.RigDraws` with leading axis N, or ``None``: the
    config's rig for every case)."""

    params: FurutaParams
    z0: jnp.ndarray
    disturbance_scale: jnp.ndarray
    rig: Any = None


class Problem(NamedTuple):
    """Everything the objective needs besides theta (a pytree; static parts in ``config``).

    Attributes:
        base: controller supplying untuned gains, model and modes.
        cases: the batch. config: simulation settings. weights: :class:`Weights`.
        Q, R: starting LQR weights (used when the LQR weights are tuned).
        delayed: rows run with the one-sample delay (:class:`Cases`; ``None``: none), when rig draws
            split the batch (``cases`` then holds the undelayed rows).
        order: (N,) integers: row i of the batch is row ``order[i]`` of ``cases`` followed by ``delayed``.
    """

    base: NdoSmc
    cases: Cases
    config: SimConfig
    weights: Weights
    Q: jnp.ndarray
    R: jnp.ndarray
    delayed: Any = None
    order: Any = None


class Aux(NamedTuple):
    """Per-case outputs of one objective evaluation (leading axis N)."""

    loss: jnp.ndarray
    J: jnp.ndarray
    status: jnp.ndarray
    metrics: jnp.ndarray
    max_abs_u: jnp.ndarray
    chattering: jnp.ndarray


def _canonical(tree):
    # Strong float64 arrays everywhere: Python floats would be weakly typed, and a
    # different weak/strong mix would be a different jit cache entry. Integer leaves (a
    # sensor noise seed) stay integers, strongly typed: a PRNG seed must be one.
    def cast(leaf):
        a = jnp.asarray(leaf)
        if jnp.issubdtype(a.dtype, jnp.integer):
            return a.astype(jnp.int64)
        return a.astype(jnp.float64) if jnp.issubdtype(a.dtype, jnp.floating) else a

    return jax.tree_util.tree_map(cast, tree)


def make_problem(base: NdoSmc, params: FurutaParams, z0, disturbance, config: SimConfig, weights: Weights = Weights(),
                 Q=None, R=None, rig: RigDraws | None = None) -> Problem:
    """Validate the inputs (concrete values) and bundle them into a :class:`Problem`.

    Args:
        base: controller (validated). params: plant parameters, fields scalars or (N,).
        z0: initial states (N, 4) (rad, rad/s). disturbance: (N,) 0/1 switches or a scalar.
        config: simulation settings (``SimConfig.fast(t_final=20.0)`` for tuning: reverse mode re-runs each
            chunk of the time loop; ``checkpoint=True`` each step as well, for the least memory and more time).
        weights: :class:`Weights`. Q, R: starting LQR weights (default: the paper's).
        rig: per-case friction (N, 4), noise seeds (N,) and/or delay switches (N,) booleans
            (:class:`tuning.rig_draws.RigDraws`; default: none); delayed rows go to ``Problem.delayed``.
    """
    from furuta_jax.model import paper

    z0 = np.asarray(z0, dtype=float)
    if z0.ndim != 2 or z0.shape[1] != 4:
        raise ValueError(f"z0 must have shape (N, 4); got {z0.shape}")
    n = z0.shape[0]
    config.validate()
    base.validate()
    for i in range(n):
        one = FurutaParams(**{f: np.broadcast_to(np.asarray(getattr(params, f), float), (n,))[i] for f in FIELDS})
        validate_inputs(base, one, z0[i], config)
    params = FurutaParams(**{f: np.broadcast_to(np.asarray(getattr(params, f), float), (n,)).copy() for f in FIELDS})
    disturbance = np.broadcast_to(np.asarray(disturbance, float), (n,)).copy()
    Q = paper.Q if Q is None else Q
    R = paper.R if R is None else R
    cases, delayed, order = Cases(params, z0, disturbance, None), None, None
    if rig is not None:
        rig = _check_rig(rig, n, config)
        cases = cases._replace(rig=rig._replace(delay=None))
        if rig.delay is not None and rig.delay.all():
            config = delayed_config(config)
        elif rig.delay is not None and rig.delay.any():
            rows = np.arange(n)
            first, second = rows[~rig.delay], rows[rig.delay]
            cases, delayed = (jax.tree_util.tree_map(lambda a, idx=idx: np.asarray(a)[idx], cases) for idx in (first, second))
            order = np.argsort(np.concatenate([first, second])).astype(np.int64)
    return _canonical(Problem(base=base, cases=cases, config=config, weights=Weights(*weights),
                              Q=np.asarray(Q, float), R=np.asarray(R, float), delayed=delayed, order=order))


def _check_rig(rig: RigDraws, n: int, config: SimConfig) -> RigDraws:
    friction = None if rig.friction is None else np.asarray(rig.friction, float)
    if friction is not None and (friction.shape != (n, 4) or not np.all(np.isfinite(friction)) or np.any(friction < 0)):
        raise ValueError(f"rig.friction must be (N, 4) = ({n}, 4) finite numbers >= 0; got shape {friction.shape}")
    seed = None if rig.seed is None else np.asarray(rig.seed)
    if seed is not None:
        if seed.shape != (n,) or not np.issubdtype(seed.dtype, np.integer) or np.any(seed < 0):
            raise ValueError(f"rig.seed must be ({n},) integers >= 0; got shape {seed.shape}, dtype {seed.dtype}")
        if config.sampling is None:
            raise ValueError("rig.seed needs sampled-data control (config.sampling) for the sensor noise")
    delay = None if rig.delay is None else np.asarray(rig.delay)
    if delay is not None:
        if delay.shape != (n,) or delay.dtype != bool:
            raise ValueError(f"rig.delay must be ({n},) booleans; got shape {delay.shape}, dtype {delay.dtype}")
        if delay.any() and (config.sampling is None or config.sampling.delay):
            raise ValueError("rig.delay needs sampled-data control (config.sampling) without its delay")
    return RigDraws(friction=friction, seed=seed, delay=delay)


def _finite(x, fill=0.0):
    return jnp.where(jnp.isfinite(x), x, fill)


def case_losses(controller, cases: Cases, config: SimConfig, weights: Weights):
    """(loss (N,), J (N,), SimResult batch) of a controller on a batch of cases (traceable)."""

    def one(p, z, e, r):
        cfg = config if r is None else apply_draw(config, r)
        return rollout(controller, p, z, cfg, disturbance_scale=e)

    rig = getattr(cases, "rig", None)
    if rig is None:  # one configuration: the batch's time loops traced once (rollout_batch)
        res = rollout_batch(controller, cases.params, cases.z0, config, cases.disturbance_scale)
    else:  # a configuration per rig draw
        res = jax.vmap(one)(cases.params, cases.z0, cases.disturbance_scale, rig)
    m = _finite(res.metrics)
    J = weights.phi1 * m[:, 0, 3] + weights.phi2 * m[:, 1, 3]
    J = J + weights.effort * _finite(res.effort) + weights.chattering * _finite(res.chattering)
    crit = config.criteria
    box = jnp.stack([crit.settle_phi1, crit.settle_rate, crit.settle_phi2, crit.settle_rate])
    miss = jnp.sum((_finite(res.final_z) / box) ** 2, axis=-1)
    failed = weights.penalty * (1.0 + jnp.log1p(miss))
    ok = (res.status == STABILIZED) & jnp.isfinite(J)
    loss = jnp.where(ok, _finite(J), failed)
    return loss, J, res


def objective(theta, problem: Problem, param: Parametrization):
    """(loss reduced over the cases (the mean by default), :class:`Aux`) at unconstrained gains theta
    (traceable, not jitted)."""
    controller = build_controller(theta, param, problem.base, problem.Q, problem.R)

    def group(cases, config):
        loss, J, res = case_losses(controller, cases, config, problem.weights)
        return Aux(loss=loss, J=J, status=res.status, metrics=res.metrics, max_abs_u=res.max_abs_u, chattering=res.chattering)

    aux = group(problem.cases, problem.config)
    if problem.delayed is not None:  # rig draws with the delay: a second (static) program, back in row order
        late = group(problem.delayed, delayed_config(problem.config))
        aux = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b])[problem.order], aux, late)
    loss = aux.loss
    w = problem.weights
    return reduce_losses(loss, w.reduction, w.alpha, w.temperature), aux


def _value(theta, problem, param):
    TRACES["value"] += 1
    return objective(theta, problem, param)


def _value_and_grad(theta, problem, param, mode):
    TRACES[f"value_and_grad/{mode}"] += 1
    if mode == "reverse":
        return jax.value_and_grad(objective, has_aux=True)(theta, problem, param)
    if mode == "forward":
        def with_value(t):
            value, aux = objective(t, problem, param)
            return value, (value, aux)

        grad, (value, aux) = jax.jacfwd(with_value, has_aux=True)(theta)
        return (value, aux), grad
    raise ValueError(f"grad_mode must be one of {GRAD_MODES}; got {mode!r}")


_value_jit = jax.jit(_value, static_argnames="param")
_value_and_grad_jit = jax.jit(_value_and_grad, static_argnames=("param", "mode"))


def objective_value(theta, problem: Problem, param: Parametrization):
    """Jit-compiled (mean loss, Aux) at theta."""
    return _value_jit(jnp.asarray(theta, jnp.float64), problem, param)


def value_and_grad(theta, problem: Problem, param: Parametrization, mode: str = "reverse"):
    """Jit-compiled ((mean loss, Aux), gradient w.r.t. theta).

    ``mode="reverse"`` (default) back-propagates through the scan; each chunk of
    ``config.block_steps()`` steps is rematerialised, so memory grows with the number
    of chunks, not of steps. ``mode="forward"`` pushes one tangent per gain forward
    (memory independent of the horizon; cost grows with the number of gains).
    """
    if mode not in GRAD_MODES:
        raise ValueError(f"grad_mode must be one of {GRAD_MODES}; got {mode!r}")
    return _value_and_grad_jit(jnp.asarray(theta, jnp.float64), problem, param, mode)


def memory_estimate(theta, problem: Problem, param: Parametrization, mode: str = "reverse") -> dict[str, int]:
    """Bytes XLA reserves for one ``value_and_grad`` call (compiles, does not run).

    Returns ``{"temp", "argument", "output", "total"}`` from the compiled executable's
    ``memory_analysis()`` (host memory on CPU, device memory on an accelerator): a check
    that checkpointing bounds memory, e.g. for 64 rollouts over 20 s.
    """
    leaves, treedef = jax.tree_util.tree_flatten(problem)

    def flat(t, leaves):
        return _value_and_grad(t, jax.tree_util.tree_unflatten(treedef, leaves), param, mode)

    compiled = jax.jit(flat).lower(jnp.asarray(theta, jnp.float64), leaves).compile()
    m = compiled.memory_analysis()
    out = {"temp": int(m.temp_size_in_bytes), "argument": int(m.argument_size_in_bytes), "output": int(m.output_size_in_bytes)}
    out["total"] = sum(out.values())
    return out


def shard_cases(problem: Problem, devices=None) -> Problem:
    """``problem`` with its cases split over ``devices`` (default ``jax.devices()``: every process's).

    The case arrays become global arrays sharded along their first axis over a one-axis mesh
    (``"cases"``), everything else is replicated, so :func:`value_and_grad` runs each device's
    share of the cases and reduces over all of them: the same loss and gradient (to rounding)
    as one process. Under ``jax.distributed`` every process calls it with the same problem.
    The number of cases (each group's, with delayed rig draws) must be a multiple of the device count.
    """
    from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

    devices = list(jax.devices() if devices is None else devices)
    mesh = Mesh(np.array(devices), ("cases",))
    groups = [g for g in (problem.cases, problem.delayed) if g is not None]
    for g in groups:
        n = np.shape(g.z0)[0]
        if n % len(devices):
            raise ValueError(f"the number of cases ({n}) must be a multiple of the number of devices ({len(devices)})")

    def put(spec):
        def one(leaf):
            a = np.asarray(leaf)
            return jax.make_array_from_callback(a.shape, NamedSharding(mesh, spec), lambda idx: a[idx])
        return one

    split = {name: jax.tree_util.tree_map(put(P("cases")), getattr(problem, name))
             for name in ("cases", "delayed") if getattr(problem, name) is not None}
    rest = jax.tree_util.tree_map(put(P()), problem._replace(cases=None, delayed=None))
    return rest._replace(**split)

"""Closed-loop simulation: the time loop and the jit/vmap entry points (the settings: :mod:`furuta_jax.sim.config`).

The closed-loop right-hand side (:mod:`furuta_jax.sim.closed_loop`) is integrated by a
:class:`~furuta_jax.solvers.Solver` under ``lax.scan``; status labels follow
:mod:`furuta_jax.status`. :func:`rollout` is the pure, traceable core (use it inside your
own ``jit``/``vmap``/``grad``); :func:`simulate` and :func:`simulate_batch` validate
concrete inputs once and call a shared compiled function.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.arguments import real_array, require
from furuta_jax._internal.pytree import cast_floats, check, is_concrete, pytree_dataclass, replace_unchecked, static_field
from furuta_jax.rig.actuator import Actuator
from furuta_jax.rig.backlash import Backlash
from furuta_jax.sim.closed_loop import closed_loop_jacobian  # noqa: F401 (re-exported)
from furuta_jax.sim.closed_loop import N_INTEGRALS, closed_loop_rhs, initial_state, rhs, rig_size, stack, torques
from furuta_jax.disturbances import Disturbance, Sinusoids
from furuta_jax.rig.friction import Friction
from furuta_jax.model.params import FurutaParams
from furuta_jax.sim import fusion, tiles
from furuta_jax.sim.config import MAX_STEPS, SimConfig
from furuta_jax.sim.loops import _advance, _Carry, _finish, _start
from furuta_jax.sim.result import SimResult, Trajectory
from furuta_jax.rig.sensors import Sampling
from furuta_jax.solvers import DEFAULT_DT, FAST_DT, RK4, SOLVERS, Solver, rk4_stable, solver_named
from furuta_jax.sim.step_checks import AccuracyWarning, accuracy_warning, check_step, step_limit  # noqa: F401 (re-exported)
from furuta_jax.status import (DIVERGED, NONFINITE, SINGULAR, STABILIZED, STATUS_NAMES, UNSETTLED, StatusCriteria)

__all__ = [
    "SimConfig", "SimResult", "Trajectory", "simulate", "simulate_batch", "batch_axes", "rollout", "rollout_batch",
    "validate_inputs",
    "closed_loop_rhs", "initial_state", "rk4_stable", "STATUS_NAMES", "STABILIZED", "DIVERGED", "SINGULAR",
    "NONFINITE", "UNSETTLED", "DEFAULT_DT", "FAST_DT", "N_INTEGRALS", "MAX_STEPS", "Disturbance", "StatusCriteria",
    "AccuracyWarning", "accuracy_warning",
]

def _step(controller, params, config: SimConfig, aux, scale, carry: _Carry, k, d_table) -> _Carry:
    # d_table: (3, 2) disturbances at t, t + dt/2, t + dt (computed outside the loop).
    dt = config.dt
    t = jnp.asarray(k * dt, carry.u_prev.dtype)
    d = tuple((scale * d_table[s, 0], scale * d_table[s, 1]) for s in range(3))

    def f(ts, ds, y):
        return rhs(controller, params, ts, ds, y, config.actuator, config.friction, backlash=config.backlash)

    x_new, u, margin = config.solver.step(f, controller, carry.x, t, d, aux, config.rig_size)
    return _advance(carry, x_new, u, margin, k == 0, t + dt, config.criteria)


_SINGLE = object()
"""``controller_axes`` of :func:`_run` for one trajectory (no batch axis)."""


def _is_batched(axes) -> bool:
    return bool(jax.tree_util.tree_leaves(axes))


def _run(controller, params, z0, config: SimConfig, scale=1.0, controller_axes=_SINGLE) -> SimResult:
    # One trajectory (controller_axes=_SINGLE), or N lanes with the time loops at the batch
    # level and only the per-step work vmapped (params leaves (N,), z0 (N, 4), scale (N,);
    # the controller shared or batched along controller_axes): under a vmap of the whole
    # run JAX traces each loop body several times over (see furuta_jax._internal.batching).
    lanes = controller_axes is not _SINGLE
    if lanes and tiles.applies(config, z0.shape[0]):  # a large forward-only batch: tile by tile (sim.tiles)
        c_axes = controller_axes if _is_batched(controller_axes) else None
        return tiles.by_tiles(lambda c, p, z, s: _run(c, p, z, config, s, controller_axes),
                              (controller, params, z0, scale), (c_axes, 0, 0, 0), z0.shape[0])
    # The initial state's dtype is the simulation's: float32 runs stay float32 throughout.
    dtype = jnp.result_type(z0)
    controller, params, config = cast_floats((controller, params, config), dtype)
    config = replace_unchecked(config, criteria=controller.status_criteria(config.criteria))  # the law's own rules
    scale = jnp.asarray(scale, dtype)
    if config.sampling is not None:
        from furuta_jax.sim.sampled import run_sampled

        if lanes:
            return jax.vmap(run_sampled, in_axes=(controller_axes, 0, 0, None, 0))(controller, params, z0, config, scale)
        return run_sampled(controller, params, z0, config, scale)
    c_axes = controller_axes if lanes and _is_batched(controller_axes) else None

    def per(f, *in_axes):  # f per lane (vmapped) or as it is for one trajectory
        return jax.vmap(f, in_axes=in_axes) if lanes else f

    n_steps = config.n_steps
    n, m = controller.state_size, config.rig_size
    carry = per(lambda c, z: _start(initial_state(c, z, config.actuator, config.backlash)), c_axes, 0)(controller, z0)
    x0 = carry.x
    chunk = config.save_every or min(config.block_steps(), n_steps)
    n_chunks, remainder = divmod(n_steps, chunk)
    aux = per(config.solver.prepare, c_axes)(controller) if c_axes is not None else config.solver.prepare(controller)
    step = per(_step, c_axes, 0, None, None if c_axes is None else 0, 0, 0, None, None)
    if config.checkpoint:  # reverse mode: each step recomputed from its carry, not its every intermediate stored
        step = jax.checkpoint(step, policy=jax.checkpoint_policies.nothing_saveable)

    def steps(carry, k0, count):
        # The disturbance depends on t only: its values at every stage time of the chunk
        # are computed up front, outside the loop, not once per trajectory and stage.
        t = jnp.asarray((k0 + jnp.arange(count)) * config.dt, dtype)
        table = config.disturbance(jnp.stack([t, t + config.dt / 2, t + config.dt], axis=-1))  # (count, 3, 2)
        body = lambda i, c: step(controller, params, config, aux, scale, c, k0 + i, table[i])  # noqa: E731
        return jax.lax.fori_loop(0, count, body, carry)

    def sample_one(controller, params, carry, k):
        z, xc = jnp.stack(carry.x[:4]), stack(carry.x[4 : 4 + n], dtype)
        t = jnp.asarray(k * config.dt, dtype)
        u = torques(controller, carry.x, t, config.actuator, config.backlash, params)[1]
        rig = jnp.stack(carry.x[4 + n : 4 + n + m]) if m else None
        return Trajectory(t, z, xc, u, controller.sliding_variable(z), rig)

    sample = per(sample_one, c_axes, 0, 0, None)

    def chunk_body(carry, k0):
        carry = steps(carry, k0, chunk)
        return carry, (sample(controller, params, carry, k0 + chunk) if config.save_every else None)

    # Reverse mode: the scan over chunks keeps only each chunk's carry; a chunk is re-run
    # (storing its steps' intermediates) when its backward pass comes. The forward pass is
    # unchanged (a checkpoint only matters under differentiation).
    chunk_body = jax.checkpoint(chunk_body)
    if config.early_exit and not config.save_every:
        # Lanes: the loop runs while any lane is alive; a finished lane's state is frozen by _advance.
        def more(state):
            c, i = state
            return (jnp.any(c.alive) if lanes else c.alive) & (i < n_chunks)

        def advance(state):
            c, i = state
            return steps(c, i * chunk, chunk), i + 1

        carry, _ = jax.lax.while_loop(more, advance, (carry, jnp.asarray(0)))
        samples = None
    else:
        carry, samples = jax.lax.scan(chunk_body, carry, jnp.arange(n_chunks) * chunk)
    if remainder:
        carry = steps(carry, n_chunks * chunk, remainder)

    trajectory = None
    if config.save_every:
        first = sample(controller, params, _Carry(x0, *carry[1:]), 0)
        trajectory = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), first, samples)
        if lanes:  # (T, N, ...) -> (N, T, ...), as a vmap of single runs returns it
            trajectory = jax.tree_util.tree_map(lambda a: jnp.moveaxis(a, 0, 1), trajectory)

    result = per(lambda c: _finish(c, n + m, config, None), 0)(carry)
    return result._replace(trajectory=trajectory)


def rollout(controller, params: FurutaParams, z0, config: SimConfig = SimConfig(), disturbance_scale=1.0) -> SimResult:
    """The pure, traceable simulation behind :func:`simulate`: no validation, no jit.

    Use it inside your own ``jit``/``vmap``/``grad``/``shard_map``; call
    ``validate_inputs`` once on concrete values first. ``disturbance_scale`` multiplies
    the configured disturbance (a leaf: 0/1 switches it per case under ``vmap``). For many
    trajectories :func:`rollout_batch` gives the same and traces faster than a ``vmap`` of this.
    """
    return _run(controller, params, z0, config, disturbance_scale)


def rollout_batch(controller, params: FurutaParams, z0, config: SimConfig = SimConfig(), disturbance_scale=1.0,
                  controller_axes=None) -> SimResult:
    """The pure, traceable simulation behind :func:`simulate_batch`: N trajectories, no validation, no jit.

    Args:
        controller: shared, or batched along axis 0 in the fields named by ``controller_axes``
            (a ``vmap`` ``in_axes`` prefix, see :func:`batch_axes`).
        params: plant parameters, each leaf a scalar (shared) or of shape (N,).
        z0: initial states (N, 4). disturbance_scale: scalar or (N,).

    Returns the same as ``jax.vmap`` of :func:`rollout` (leading axis N), computed with the
    time loops over the whole batch and only the step vmapped, so each loop body is traced
    once; a lane whose trajectory had its event stays frozen while the others run on.
    """
    z0 = jnp.asarray(z0)
    lanes = lambda a: jnp.broadcast_to(jnp.asarray(a, z0.dtype), z0.shape[:1])  # noqa: E731
    return _run(controller, jax.tree_util.tree_map(lanes, params), z0, config, lanes(disturbance_scale), controller_axes)


_run_jit = jax.jit(_run)


def _member(tree, axes, index: int = 0):
    """Member ``index`` of a batched tree (axes: a vmap in_axes prefix, None: unbatched)."""
    if axes is None:
        return tree
    def take(ax, leaf):  # NumPy for values: an eager jnp.take compiles a program per shape
        if ax is None:
            return leaf
        return jnp.take(leaf, index, axis=ax) if isinstance(leaf, jax.core.Tracer) else np.take(np.asarray(leaf), index, axis=ax)

    return jax.tree_util.tree_map(take, axes, tree, is_leaf=lambda a: a is None)


def _members(tree, axes) -> list:
    """[(member, rows)]: each distinct member of a batched tree and the batch rows it takes
    (rows None: every row; a traced or unbatched tree is one member)."""
    from furuta_jax.sim.step_checks import _fingerprint

    if axes is None or not _is_batched(axes) or not is_concrete(tree):
        return [(_member(tree, axes), None)]
    pairs: list = []  # (axis, leaf) of every batched leaf: tree_leaves(axes) drops the None axes, so zip would misalign
    jax.tree_util.tree_map(lambda ax, leaf: pairs.append((ax, leaf)), axes, tree, is_leaf=lambda a: a is None)
    sizes = [np.shape(leaf)[ax] for ax, leaf in pairs if ax is not None]
    groups: dict = {}
    for i in range(max(sizes, default=1)):
        member = _member(tree, axes, i)
        groups.setdefault(_fingerprint(member), (member, []))[1].append(i)
    return [(member, np.asarray(rows)) for member, rows in groups.values()]


def _rows(params: FurutaParams, rows):
    """The plants of ``rows`` of a batch (fields scalar or (N,))."""
    if rows is None:
        return params
    return jax.tree_util.tree_map(lambda a: np.asarray(a)[rows] if np.ndim(a) else a, params)


_X64_WARNED = []


def _warn_float32(dtype) -> None:
    if dtype == jnp.float32 and not jax.config.jax_enable_x64 and not _X64_WARNED:
        _X64_WARNED.append(True)
        warnings.warn("furuta_jax: simulating in float32 because jax_enable_x64 is off; the observer's stiff pole "
                      "and 20 s horizons want float64: call jax.config.update('jax_enable_x64', True) first",
                      stacklevel=3)


def validate_inputs(controller, params: FurutaParams, z0, config: SimConfig, controller_axes=None) -> None:
    """Raise ``ValueError`` for bad inputs to :func:`simulate` (values only, not tracers);
    warn (:class:`AccuracyWarning`) where the solver is known to be inaccurate for the controller."""
    check_types(controller, params, config)
    config.validate()
    params.validate()
    controller.validate()
    if controller_axes is not None and type(controller_axes) is not type(controller):
        raise ValueError(f"controller_axes must be None or an in_axes tree of the controller's type "
                         f"(batch_axes(controller, Omega=0)); got {type(controller_axes).__name__}")
    check("z0", z0, lambda v: v.shape[-1:] == (4,), "of shape (4,): [phi1, phi1dot, phi2, phi2dot]")
    check("z0", z0, lambda v: np.all(np.isfinite(v)), "finite")
    for member, rows in _members(controller, controller_axes):  # every distinct controller on its plants
        check_step(member, _rows(params, rows), config)
        message = accuracy_warning(member, config)
        if message:
            warnings.warn(message, AccuracyWarning, stacklevel=3)


def check_types(controller, params, config) -> None:
    """Raise ``ValueError`` naming the argument unless controller, params and config have the simulator's types."""
    from furuta_jax.controllers.base import Controller

    require("controller", controller, Controller, "a Controller (NdoSmc, CoupledSmc, StateFeedback, SwingUp or your own)")
    require("params", params, FurutaParams, "a FurutaParams")
    require("config", config, SimConfig, "a SimConfig")


def _as_state(z0, name: str = "z0") -> jnp.ndarray:
    from furuta_jax._internal.pytree import as_float

    z0 = as_float(name, z0)
    # Python numbers come in as float64 NumPy arrays: they take JAX's default float.
    dtype = jnp.result_type(float) if z0.dtype == np.float64 else z0.dtype
    return jnp.asarray(z0, dtype=dtype)


def _run_batch(controller, params, z0, config: SimConfig, scale, controller_axes):
    return _run(controller, params, z0, config, scale, controller_axes)


_run_batch_jit = jax.jit(_run_batch, static_argnames="controller_axes")


def batch_axes(tree, **batched: int):
    """A vmap ``in_axes`` prefix for a dataclass ``tree``: None except the named fields.

    Example: ``batch_axes(ndo_smc, Omega=0)`` batches only the boundary layer.
    """
    import dataclasses

    if not dataclasses.is_dataclass(tree) or isinstance(tree, type):
        raise ValueError(f"tree must be a dataclass instance (a controller or another pytree dataclass); got {type(tree).__name__}")
    axes = jax.tree_util.tree_map(lambda _: None, tree)
    return replace_unchecked(axes, **batched)


def simulate_batch(controller, params: FurutaParams, z0, config: SimConfig = SimConfig(), *, disturbance_scale=None,
                   controller_axes=None, disturbance=None) -> SimResult:
    """Simulate a batch of N cases in one vmapped, jit-compiled call.

    Args:
        controller: a controller shared by all cases, or batched along axis 0 in the
            fields named by ``controller_axes`` (see :func:`batch_axes`).
        params: plant parameters; each field a scalar or an array of shape (N,).
        z0: initial states, shape (N, 4).
        config: shared settings.
        disturbance_scale: per-case multiplier of the configured disturbance, shape (N,)
            (0/1 switches it; ``None``: 1 for all).
        controller_axes: ``None`` (shared controller) or an ``in_axes`` prefix for it.
        disturbance: the old name of ``disturbance_scale`` (deprecated).

    Returns:
        A ``SimResult`` whose leaves have leading axis N.
    """
    if disturbance is not None:
        if disturbance_scale is not None:
            raise ValueError("pass disturbance_scale only (disturbance is its old name)")
        warnings.warn("simulate_batch(disturbance=...) is now disturbance_scale=...", DeprecationWarning, stacklevel=2)
        disturbance_scale = disturbance
    z0 = _as_state(z0)
    check("z0", z0, z0.ndim == 2 and z0.shape[-1] == 4, "of shape (N, 4)")
    if disturbance_scale is not None:
        real_array("disturbance_scale", disturbance_scale)
        check("disturbance_scale", disturbance_scale, lambda v: (v.ndim == 0 or v.shape == (z0.shape[0],)) & np.all(np.isfinite(v)),
              f"finite, a scalar or of shape ({z0.shape[0]},)")
    validate_inputs(controller, params, z0, config, controller_axes)
    _warn_float32(z0.dtype)
    n = z0.shape[0]
    params = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(jnp.asarray(a, z0.dtype), (n,)), params)
    scale = jnp.broadcast_to(jnp.asarray(1.0 if disturbance_scale is None else disturbance_scale, z0.dtype), (n,))
    controller, params, config = cast_floats((controller, params, config), z0.dtype)
    if fusion.pays(n, config.n_steps, controller, params, z0, scale):  # a large batch, never differentiated
        run = fusion.fused_jit(_run_batch, "controller_axes")
        return run(controller, params, z0, fusion.straight(config), scale, controller_axes=controller_axes)
    return _run_batch_jit(controller, params, z0, config, scale, controller_axes=controller_axes)


def simulate(controller, params: FurutaParams, z0, config: SimConfig = SimConfig()) -> SimResult:
    """Simulate the closed loop from z0 and return status and metrics (jit-compiled).

    Args:
        controller: a :class:`~furuta_jax.controllers.Controller` (NdoSmc, CoupledSmc,
            StateFeedback or your own).
        params: plant parameters (variations go here; the controller keeps its own model).
        z0: initial state [phi1, phi1dot, phi2, phi2dot], shape (4,), rad and rad/s (a list
            works); its dtype sets the simulation's (float64 when x64 is enabled).
        config: :class:`SimConfig`.

    Wrap in ``jax.vmap`` to batch over initial conditions, parameters or gains; inputs are
    validated where they are concrete. Compiled once per controller type, static config and shape.
    It also runs inside your own ``jax.jit``/``jax.grad`` (the concrete inputs checked once, at
    tracing); :func:`rollout` is the pure, traceable core without checks for ``jit``/``vmap``/``grad``
    or ``shard_map`` code of your own.
    """
    z0 = _as_state(z0)
    validate_inputs(controller, params, z0, config)
    _warn_float32(z0.dtype)
    # Strongly typed leaves of the simulation dtype: Python floats or weak-typed arrays
    # would otherwise make new values look like new types and retrace.
    controller, params, config = cast_floats((controller, params, config), z0.dtype)
    return _run_jit(controller, params, z0, config)

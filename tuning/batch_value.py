"""The value of the tuning objective on a batch of candidates: fused where it pays, split over the devices.

A search's value-only evaluations (CMA-ES's generations, the budget classification's starts) never
differentiate, so they can take the forward-only route of the maps (:mod:`furuta_jax.sim.fusion`):
the solvers' stages traced as straight-line code and compiled with XLA:CPU's multi-output fusion,
where :func:`furuta_jax.sim.fusion.pays` says it does (enough lanes a device, enough steps over the
run). The candidates are split over the process's devices (a ``shard_map`` over a one-axis mesh,
each device its share of the thetas and every case), so a 2-core machine with 2 JAX CPU devices runs
both cores; the batch is padded to a multiple of the device count with copies of its last row.

Measured (12 candidates x 19 cases x 20 000 steps at dt = 5e-4 s, one device, load ~3): 0.56 s of
CPU fused against 0.94 s through the plain jitted vmap, the same losses to 3e-16 (relative).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.sim import fusion
from furuta_jax.tuning import objective as obj

__all__ = ["value_program", "fused_pays"]


def _batch_value(thetas, problem, param):
    obj.TRACES["batch_value"] += 1
    loss, aux = jax.vmap(obj.objective, in_axes=(0, None, None))(thetas, problem, param)
    return loss, aux.status


@lru_cache(maxsize=16)
def _program(devices: tuple, fused: bool, param):
    """The compiled value of a batch on ``devices`` (one: a plain jit; several: a shard_map over the thetas)."""
    def run(thetas, problem):
        return _batch_value(thetas, problem, param)

    if len(devices) > 1:
        from jax.sharding import Mesh, PartitionSpec as P

        mesh = Mesh(np.array(devices), ("thetas",))
        run = jax.shard_map(run, mesh=mesh, in_specs=(P("thetas"), P()), out_specs=(P("thetas"), P("thetas")),
                            check_vma=False)
    return fusion.fused_jit(run) if fused else jax.jit(run)


def _rows(problem) -> int:
    groups = [g for g in (problem.cases, problem.delayed) if g is not None]
    return int(sum(np.shape(g.z0)[0] for g in groups))


def fused_pays(problem, size: int, calls: int, n_devices: int) -> bool:
    """True where ``calls`` evaluations of ``size`` candidates on ``problem`` run faster fused
    (:func:`furuta_jax.sim.fusion.pays` on their lanes and steps; inputs concrete)."""
    lanes = size * _rows(problem)
    return fusion.pays(lanes, calls * problem.config.n_steps, problem, lanes_per_device=lanes // n_devices)


def value_program(problem, param, calls: int = 1, devices=None) -> Callable:
    """``value(thetas (S, n)) -> (loss (S,), status (S, N))`` as NumPy arrays: the objective of each
    candidate and the status code of each of its cases (``N``: the problem's rows, in case order).

    Args:
        problem: a :class:`tuning.objective.Problem` (concrete). param: what theta holds.
        calls: about how many times the search will call it (the fused program's longer compile pays
            only over enough trajectory-steps). devices: the devices to split the candidates over
            (default: every local device of JAX's default backend).
    """
    devices = tuple(jax.local_devices() if devices is None else devices)
    prepared: dict = {}

    def value(thetas):
        thetas = np.asarray(thetas, dtype=np.float64)
        size = thetas.shape[0]
        n_dev = len(devices) if size >= len(devices) else 1
        padded = -(-size // n_dev) * n_dev
        if padded not in prepared:  # one program (and one straight-stage problem) per padded batch size
            fused = fused_pays(problem, padded, calls, n_dev)
            prob = problem._replace(config=fusion.straight(problem.config)) if fused else problem
            prepared[padded] = (_program(devices[:n_dev], fused, param), prob)
        program, prob = prepared[padded]
        x = np.concatenate([thetas, np.repeat(thetas[-1:], padded - size, axis=0)]) if padded > size else thetas
        loss, status = program(jnp.asarray(x), prob)
        return np.asarray(loss)[:size], np.asarray(status)[:size]

    return value

"""The budget-aware objective: which training cases can be recovered at the torque limit, and what the others need.

Before tuning at a finite ``u_max`` (with ``classify``), each training case is simulated at
that limit by every candidate: the multi-start batch of NDO-SMC gain sets (the start and
``starts - 1`` spread points, :func:`tuning.search.spread_starts`, one compiled batch) and,
when the registry has it, the swing-up hand-over (``swing_up``). A case some NDO-SMC
candidate stabilizes is *recoverable* and stays in the loss; the others are taken out of
it and reported (tuned.json ``history.search.budget``) with the least torque limit the
starting gains need for them (:func:`least_torque`, a batched bisection as in
``experiments/torque_budget.py``) and whether the swing-up hand-over recovers them at the
limit. The failure penalty of a case no gains can save is thus no longer most of the loss.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.sim.simulation import STABILIZED, rollout, simulate_batch
from furuta_jax.tuning.cases import as_arrays

__all__ = ["least_torque", "classify_training", "U_MAX_HIGH"]

U_MAX_HIGH = 50.0
"""Upper end (N m) of the bisection of the least torque limit; a case that fails there needs more (reported as None)."""


def _with_limit(config, u):
    return dataclasses.replace(config, actuator=dataclasses.replace(config.actuator, u_max=u))


def _status_grid(controller, params, z0, dist, config, limits):
    def one(p, z, e, lims):
        return jax.vmap(lambda u: rollout(controller, p, z, _with_limit(config, u), disturbance_scale=e).status)(lims)

    return jax.vmap(one)(params, z0, dist, limits)


_status_grid_jit = jax.jit(_status_grid)


def _statuses(controller, params, z0, dist, config, limits):
    """Status codes (N, L) of case i at its limits (N, L), one compiled program per shape."""
    return np.asarray(_status_grid_jit(controller, params, jnp.asarray(z0, jnp.float64), jnp.asarray(dist, jnp.float64),
                                       config, jnp.asarray(limits, jnp.float64)))


def least_torque(controller, params, z0, dist, config, lo, hi: float = U_MAX_HIGH, rounds: int = 3, k: int = 8):
    """Least torque limit (N m) in [lo, hi] under which ``controller`` stabilizes each case, or ``None``.

    Args:
        params: plant parameters (fields (N,)). z0: (N, 4) initial states. dist: (N,) 0/1 switches.
        config: simulation settings (the limit is replaced). lo: lower end (N m, > 0), per case (N,) or one.
        hi: upper end. rounds, k: bisection rounds (>= 1) of k (>= 2) limits each (geometric grid of each
            case's bracket, its ends included).

    Each round simulates the k limits of every case in one vmapped call and keeps the bracket
    between the largest failing and the smallest stabilizing limit; returns (values (N,) list with
    ``None`` where even ``hi`` fails, the bracket's relative width)."""
    if rounds < 1 or k < 2:
        raise ValueError(f"rounds must be >= 1 and k >= 2; got rounds = {rounds}, k = {k}")
    n = np.asarray(z0).shape[0]
    lo = np.broadcast_to(np.asarray(lo, float), (n,)).copy()
    hi = np.full(n, float(hi))
    ok_hi = None
    for _ in range(rounds):
        grid = np.exp(np.linspace(np.log(lo), np.log(hi), k, axis=1))
        grid[:, -1] = hi  # the bracket's end exactly: the first round's last column is the check at ``hi``
        ok = _statuses(controller, params, z0, dist, config, grid) == STABILIZED
        if ok_hi is None:  # one program shape for every round (the check at hi is not a second compile)
            ok_hi = ok[:, -1].copy()
        first = np.where(ok.any(axis=1), np.argmax(ok, axis=1), k - 1)
        new_hi = grid[np.arange(n), first]
        new_lo = np.where(first > 0, grid[np.arange(n), np.maximum(first - 1, 0)], grid[:, 0] / 2)
        lo, hi = np.where(ok_hi, new_lo, lo), np.where(ok_hi, new_hi, hi)
    return [float(h) if good else None for h, good in zip(hi, ok_hi)]


def _swing_up_status(cfg, params, z0, dist, config):
    """Status codes (N,) of the swing-up hand-over on the cases, or ``None`` when the registry has none."""
    from furuta_jax.controllers.registry import controller_names, make_controller

    if "swing_up" not in controller_names():
        return None
    try:
        ctrl = make_controller("swing_up")
        return np.asarray(simulate_batch(ctrl, params, jnp.asarray(z0), config, disturbance_scale=jnp.asarray(dist)).status)
    except (ValueError, TypeError) as e:  # a hybrid that cannot run these settings: say so, do not guess
        return f"not run: {e}"


def classify_training(cfg, train: list, param, theta0, *, log: Callable[[str], None] = lambda m: None):
    """(the training cases to tune on, the classification record or ``None``) of a run.

    Without ``cfg.classify`` or a finite ``u_max`` the cases are returned as they are."""
    u_max = cfg.rig.u_max
    if not cfg.classify or u_max is None or not math.isfinite(u_max):
        return train, None
    from furuta_jax.tuning.loop import build_problem
    from furuta_jax.tuning.batch_value import value_program
    from furuta_jax.tuning.search import spread_starts

    problem = build_problem(cfg, train, rig_draws=False)
    starts = spread_starts(theta0, cfg.sigma, max(2, cfg.starts), cfg.train_seed)
    params, z0, dist = as_arrays(train, cfg.nominal())
    config = cfg.sim_config()
    # The swing-up's run depends on nothing else here: on a thread, its compile overlaps the others'
    with ThreadPoolExecutor(max_workers=1) as pool:
        swing_run = pool.submit(_swing_up_status, cfg, params, z0, dist, config)
        _, status = value_program(problem, param)(starts)
        # build_problem may split delayed rows; without rig draws the rows are the cases in order
        recover = (status == STABILIZED).any(axis=0)
        lost = np.flatnonzero(~recover)
        needs = least_torque(cfg.start_controller(), jax.tree_util.tree_map(lambda a: np.asarray(a)[lost], params),
                             z0[lost], dist[lost], config, lo=u_max) if lost.size else []
        swing = swing_run.result()
    record = {"u_max": float(u_max), "candidates": int(starts.shape[0]) + (1 if isinstance(swing, np.ndarray) else 0),
              "recoverable": [int(i) for i in np.flatnonzero(recover)],
              "not_recoverable": [{"case": int(i), "ic": train[int(i)]["ic"] if isinstance(train[int(i)], dict) else None,
                                   "needs_u_max": need,
                                   "swing_up_recovers": (bool(swing[i] == STABILIZED) if isinstance(swing, np.ndarray) else None)}
                                  for i, need in zip(lost, needs)],
              "swing_up": "registry swing_up" if isinstance(swing, np.ndarray) else (swing or "not registered")}
    for item in record["not_recoverable"]:
        need = "more than 50" if item["needs_u_max"] is None else f"{item['needs_u_max']:.3g}"
        log(f"case {item['case']}: no candidate recovers it at u_max {u_max:g} N m (the starting gains need {need} N m); "
            "reported, not tuned")
    if not recover.any():
        log("warning: no candidate recovers any training case at this torque limit; tuning on all of them")
        return train, record
    return [c for c, ok in zip(train, recover) if ok], record

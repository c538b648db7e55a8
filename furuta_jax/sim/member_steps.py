"""The step-size rule on every member of a batch, not on its mean plant.

A batch's plants (fields of shape (N,)) can differ by orders of magnitude in their closed-loop
rates: one case with ``J1`` scaled by 0.01 among 99 nominal ones needs a step several times
smaller. :func:`check_members` samples the closed-loop Jacobian of every distinct plant (one
vmapped program, in blocks of ``_BLOCK``) and refuses the step if any member breaks the
solver's rule (:meth:`furuta_jax.solvers.Solver.rule_limit`: RK4 stable on the sampled rates
and, for Lawson RK4, its accuracy bound); the message names the stiffest member. A member whose
step breaks the rule would otherwise blow up numerically and be labelled ``diverged``, a
physical label for a numerical failure.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import numpy as np

from furuta_jax.model.params import FIELDS, FurutaParams

if TYPE_CHECKING:
    from furuta_jax.sim.config import SimConfig

__all__ = ["padded_size", "distinct_plants", "member_rates", "sampled_rates", "rate_limits", "batch_limits", "controllers_limits", "check_members", "rule_limit"]

_BLOCK = 1024
"""Plants per vmapped Jacobian call (padded to a power of two >= 8, so few programs are compiled)."""

_JIT: list = []


def distinct_plants(params: FurutaParams) -> tuple[np.ndarray, np.ndarray]:
    """(rows (U, 6), first (U,)): the distinct plants of a batch as rows of ``FIELDS``, in the
    order of their first member, and that member's index (a scalar plant: one row, index 0)."""
    values = [np.atleast_1d(np.asarray(getattr(params, f), dtype=float)).reshape(-1) for f in FIELDS]
    n = max(v.shape[0] for v in values)
    table = np.stack([np.broadcast_to(v, (n,)) for v in values], axis=1)
    rows, first = np.unique(table, axis=0, return_index=True)
    order = np.argsort(first)
    return rows[order], first[order]


def padded_size(n: int) -> int:
    """``n`` rows padded to a power of two >= 8: the vmapped Jacobian programs then compile for few shapes."""
    return max(8, 1 << max(n - 1, 0).bit_length())


def _jacobian_program(controllers: bool = False):
    """The vmapped Jacobian over plants (and with ``controllers`` over a leading controller axis too)."""
    if not _JIT:
        from furuta_jax.sim.closed_loop import _jacobian

        over_plants = jax.vmap(_jacobian, in_axes=(None, 0, None, None, None))
        _JIT.extend([jax.jit(over_plants), jax.jit(jax.vmap(over_plants, in_axes=(0, None, None, None, None)))])
    return _JIT[1 if controllers else 0]


def _jacobians(controller, rows: np.ndarray, config: SimConfig, controllers: bool = False) -> np.ndarray:
    """Jacobians (U, k, k) of ``controller`` on the plants ``rows`` (U, 6); with ``controllers``, of a
    batch of controllers (leaves with a leading axis S) on each: (S, U, k, k)."""
    out = []
    for start in range(0, rows.shape[0], _BLOCK):
        block = rows[start : start + _BLOCK]
        size = padded_size(block.shape[0])
        padded = np.concatenate([block, np.repeat(block[-1:], size - block.shape[0], axis=0)])
        plants = FurutaParams(**{f: padded[:, i] for i, f in enumerate(FIELDS)})
        jac = _jacobian_program(controllers)(controller, plants, config.actuator, config.friction, config.backlash)
        out.append(np.asarray(jac)[..., : block.shape[0], :, :])
    return np.concatenate(out, axis=-3)


def _sampled(controller, config: SimConfig):
    """(controller, solver) whose rates the rule samples: with sampled-data control only the
    plant is integrated between samples, by RK4, under a held torque."""
    if config.sampling is None:
        return controller, config.solver
    from furuta_jax.sim.sampled import _Hold
    from furuta_jax.solvers import RK4

    return _Hold(), RK4(config.dt)


def sampled_rates(controller, J: np.ndarray, solver) -> np.ndarray:
    """(U, k) complex: the rates (1/s) ``solver`` samples from the closed-loop Jacobians ``J`` (U, k, k) of
    ``controller`` (each less its exactly integrated part); NaN rows where a Jacobian is not finite."""
    exact = solver.exact_part(controller)
    m = J.shape[-1] - exact.shape[0]
    J = J - np.pad(exact, [(0, m), (0, m)])
    finite = np.all(np.isfinite(J), axis=(1, 2))
    rates = np.full(J.shape[:2], np.nan, dtype=complex)
    if finite.any():
        rates[finite] = np.linalg.eigvals(J[finite])
    return rates


def member_rates(controller, params: FurutaParams, config: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    """(rates (U, k) complex, first (U,)): for each distinct plant of ``params`` the closed-loop
    rates (1/s) at the upright state that the solver samples (the Jacobian less its exactly
    integrated part); the rows of members whose Jacobian is not finite are NaN."""
    controller, solver = _sampled(controller, config)
    rows, first = distinct_plants(params)
    return sampled_rates(controller, _jacobians(controller, rows, config), solver), first


def rate_limits(rates: np.ndarray, first: np.ndarray, solver) -> dict:
    """:func:`batch_limits`' record from the members' sampled rates (U, k) and their first indices (U,)."""
    ok = np.all(np.isfinite(rates), axis=1)
    if not ok.any():
        return {"stability": np.inf, "accuracy": np.inf, "stiffest": 0, "fastest_rate": 0.0}
    good = rates[ok]
    # One member's stable steps are [0, its limit]; the batch's are their intersection, so the
    # limit over the members is the limit of the union of their rates.
    fastest = np.max(np.abs(good), axis=1)
    return {"stability": float(solver.stability_limit(good.ravel())), "accuracy": float(solver.accuracy_limit(good.ravel())),
            "stiffest": int(first[ok][np.argmax(fastest)]), "fastest_rate": float(np.max(fastest))}


def batch_limits(controller, params: FurutaParams, config: SimConfig) -> dict:
    """The rule's step limits (s) over every member of a batch (fields scalar or (N,)).

    Returns ``{"stability": s, "accuracy": a, "stiffest": i, "fastest_rate": r}``: the largest
    step for which RK4 is stable (``safety`` times over) on every member's sampled rates, the
    solver's accuracy bound on them (``inf`` without one), the index of the member with the
    fastest sampled rate and that rate r (1/s). Members whose Jacobian is not finite have
    nothing to size the step by (``inf``, as :func:`furuta_jax.sim.step_checks.step_limit`)."""
    _, solver = _sampled(controller, config)
    rates, first = member_rates(controller, params, config)
    return rate_limits(rates, first, solver)


def controllers_limits(controllers, size: int, params: FurutaParams, config: SimConfig) -> list[dict]:
    """:func:`batch_limits` of each of ``size`` controllers (every leaf batched along axis 0) on the same
    plants ``params``: their Jacobians in one vmapped program, not one program call a controller."""
    member = lambda i: jax.tree_util.tree_map(lambda a: np.asarray(a)[i], controllers)  # noqa: E731
    if config.sampling is not None:  # the rule samples the held plant alone: the same limits for every controller
        return [batch_limits(member(0), params, config)] * size
    rows, first = distinct_plants(params)
    J = _jacobians(controllers, rows, config, controllers=True)
    return [rate_limits(sampled_rates(member(i), J[i], config.solver), first, config.solver) for i in range(size)]


def _plant_text(params: FurutaParams, index: int) -> str:
    values = {f: np.atleast_1d(np.asarray(getattr(params, f), dtype=float)).reshape(-1) for f in FIELDS}
    return ", ".join(f"{f} = {v[min(index, v.size - 1)]:.4g}" for f, v in values.items())


def check_members(controller, params: FurutaParams, config: SimConfig) -> None:
    """Raise ``ValueError`` if ``config.dt`` breaks the step-size rule (stability, or Lawson
    RK4's accuracy bound) on any plant of ``params`` (fields scalar or (N,)); the message names
    the largest step that passes and, for a batch, its stiffest member (index and fields)."""
    limits = batch_limits(controller, params, config)
    _, solver = _sampled(controller, config)
    n = max(np.size(getattr(params, f)) for f in FIELDS)
    where = "this controller and plant" if n == 1 else (
        f"every plant of the batch (the stiffest: case {limits['stiffest']} of {n}, {_plant_text(params, limits['stiffest'])})")
    limit = min(limits["stability"], limits["accuracy"])
    if config.dt > limit * (1 + 1e-12):
        bound = (f" and |rate| dt <= {solver.accuracy_reach:g} on the fastest (accuracy), {limits['fastest_rate']:.3g} 1/s"
                 if solver.accuracy_reach else "")
        raise ValueError(f"dt must be at most {limit:.3g} s for the {solver.name} solver with {where} "
                         f"(step-size rule: RK4 stable on the closed-loop rates it samples{bound}); got dt = {config.dt:g} s")


def rule_limit(controller, params: FurutaParams, config: SimConfig) -> float:
    """The largest step (s) the solver's step-size rule allows on every plant of ``params``
    (one plant: :func:`furuta_jax.sim.step_checks.step_limit`, which may be stored)."""
    rows, _ = distinct_plants(params)
    if rows.shape[0] == 1:
        from furuta_jax.sim.step_checks import step_limit

        return step_limit(controller, jax.tree_util.tree_map(lambda a: np.asarray(a).reshape(-1)[0], params), config)
    limits = batch_limits(controller, params, config)
    return min(limits["stability"], limits["accuracy"])

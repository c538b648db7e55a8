"""The step-size rule inside a search: candidates whose gains the run's step cannot simulate are kept out.

A simulation refuses a step that breaks the solver's step-size rule
(:func:`furuta_jax.sim.step_checks.check_step`), but the tuning objective is traced, so nothing
checks it there: a search left alone drifts into gains (a fast sliding surface, large switching
gains) whose closed-loop rates the run's ``dt`` does not resolve, and tunes on the integrator's
error. :class:`StepRule` applies the rule to each candidate before it counts: the largest step the
rule allows (:func:`furuta_jax.sim.member_steps.batch_limits`: RK4 stable, ``safety`` times over, on
the closed-loop rates at the upright state, and Lawson RK4's accuracy bound) on every plant a case
can draw (:func:`rule_plants`: the training plants and the corners of the cases' parameter box, so a
held-out plant is covered too). A candidate whose limit is below ``dt`` is beyond the bound: CMA-ES
moves it onto the bound along the segment toward its best admitted point (:meth:`StepRule.project`)
and evaluates it there (the moved point is what it learns from: the best gains of these runs sit on
the bound, where rejecting half the samples stalls the search), and ranks any it cannot move below
every admitted one (:func:`rejected_loss`, ordered by how far beyond); a guarded Adam step to such a
point is taken back like one that loses a case; neither can be the best point. The searches count the
candidates beyond the bound (``rejected_rule`` in each record, the total in tuned.json's
``history.search.step_rule``).
"""

from __future__ import annotations

import itertools
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.model.params import FIELDS, PAPER_VARIATION, FurutaParams
from furuta_jax.sim.member_steps import controllers_limits, padded_size
from furuta_jax.tuning.cases import as_arrays
from furuta_jax.tuning.parametrization import Parametrization, build_controller

__all__ = ["StepRule", "step_rule", "rule_plants", "box_corners", "rejected_loss", "REJECTED_LOSS", "PROJECT_ROUNDS"]

PROJECT_ROUNDS = 8
"""Halvings of the segment when a candidate is moved onto the bound (it ends within 1/256 of the segment of it)."""
REJECTED_LOSS = 1e12
"""Loss of a rejected candidate at its bound (a loss is at most the failure penalty times a few per case, far below)."""


def rejected_loss(limits, dt: float) -> np.ndarray:
    """The loss CMA-ES ranks a rejected candidate by: :data:`REJECTED_LOSS` times (1 + log(dt / limit)),
    larger the further beyond the bound (``limits`` (S,) in s; the admitted ones are not changed by the caller)."""
    limits = np.asarray(limits, dtype=float)
    ratio = np.where(limits > 0, dt / np.maximum(limits, 1e-300), np.inf)
    return REJECTED_LOSS * (1.0 + np.log(np.minimum(np.maximum(ratio, 1.0), 1e300)))


def box_corners(nominal: FurutaParams, spread: float) -> FurutaParams:
    """The 2^5 plants (fields (32,)) at the corners of the cases' parameter box: each field f of
    ``PAPER_VARIATION`` scaled by 1 -+ spread (v_f - 1) (:mod:`tuning.cases`)."""
    names = list(PAPER_VARIATION)
    corners = np.array(list(itertools.product(*[(1.0 - spread * (PAPER_VARIATION[f] - 1.0),
                                                 1.0 + spread * (PAPER_VARIATION[f] - 1.0)) for f in names])))
    values = {f: float(np.asarray(getattr(nominal, f))) * (corners[:, names.index(f)] if f in names else np.ones(len(corners)))
              for f in FIELDS}
    return FurutaParams(**values)


def rule_plants(cfg, cases: Sequence) -> FurutaParams:
    """The plants a run's candidates are checked on: those of ``cases`` and the corners of the widest
    parameter box of the run's two case groups (fields (N + 32,))."""
    params, _, _ = as_arrays(cases, cfg.nominal())
    spread = max(cfg.case_spec().spread, cfg.case_spec("hard_cases").spread)
    corners = box_corners(cfg.nominal(), spread)
    n = max(np.size(getattr(params, f)) for f in FIELDS)
    return FurutaParams(**{f: np.concatenate([np.broadcast_to(np.asarray(getattr(params, f), float).reshape(-1), (n,)),
                                              np.asarray(getattr(corners, f), float)]) for f in FIELDS})


def _controllers(thetas, param, base, Q, R):
    return jax.vmap(lambda t: build_controller(t, param, base, Q, R))(thetas)


_controllers_jit = jax.jit(_controllers, static_argnames="param")


class StepRule:
    """The step-size rule of a run on candidate thetas (see the module).

    Args:
        param: what theta holds. base: the controller supplying the untuned gains and the model.
        plants: the plants to check on (fields (N,)). config: the run's
            :class:`~furuta_jax.sim.simulation.SimConfig` (its ``dt`` is the bound).
        Q, R: starting LQR weights (for a run that tunes some of them).
    """

    def __init__(self, param: Parametrization, base, plants: FurutaParams, config, Q=None, R=None):
        self.param, self.base, self.plants, self.config = param, base, plants, config
        self.Q = None if Q is None else jnp.asarray(Q)
        self.R = None if R is None else jnp.asarray(R)
        self.dt = float(config.dt)

    def limit(self, theta) -> float:
        """The largest step (s) the rule allows for the gains at ``theta`` (n,) on every plant (``0.0`` where the
        gains are not finite: nothing can simulate them)."""
        return float(self.limits(np.asarray(theta, dtype=float)[None])[0])

    def limits(self, thetas) -> np.ndarray:
        """:meth:`limit` of each row of ``thetas`` (S, n): (S,) in s. The candidates' controllers and their
        Jacobians on every plant are two vmapped programs (the batch padded to a power of two >= 8, so
        few shapes compile), the limits from their rates one candidate at a time."""
        x = np.asarray(thetas, dtype=float)
        size = x.shape[0]
        padded = padded_size(size)
        x = np.concatenate([x, np.repeat(x[-1:], padded - size, axis=0)]) if size else x
        out = np.zeros(size)
        if not size:
            return out
        ctrls = jax.tree_util.tree_map(np.asarray, _controllers_jit(jnp.asarray(x), self.param, self.base, self.Q, self.R))
        finite = np.all([np.isfinite(leaf.reshape(padded, -1)).all(axis=1) for leaf in jax.tree_util.tree_leaves(ctrls)],
                        axis=0)[:size]
        if finite.any():
            limits = controllers_limits(ctrls, size, self.plants, self.config)
            out[finite] = [min(lim["stability"], lim["accuracy"]) for lim, ok in zip(limits, finite) if ok]
        return out

    def beyond(self, limits) -> np.ndarray:
        """True where a step limit (s; any shape) is below the run's dt (to rounding): beyond the bound."""
        return np.asarray(limits) < self.dt * (1 - 1e-12)

    def admits(self, thetas) -> tuple[np.ndarray, np.ndarray]:
        """(admitted (S,) bool: limit >= dt, limits (S,) in s) of candidates ``thetas`` (S, n)."""
        lim = self.limits(thetas)
        return ~self.beyond(lim), lim

    def screen(self, thetas, loss) -> tuple[np.ndarray, np.ndarray]:
        """(loss (S,) with each rejected candidate's replaced by :func:`rejected_loss`, rejected (S,) bool)
        of the candidates ``thetas`` (S, n) and their losses (S,)."""
        ok, lim = self.admits(thetas)
        return np.where(ok, np.asarray(loss, dtype=float), rejected_loss(lim, self.dt)), ~ok

    def project(self, thetas, anchor, rounds: int = PROJECT_ROUNDS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(thetas (S, n) with each one beyond the bound moved onto it, beyond (S,) bool, limits (S,) s of the
        returned thetas).

        A candidate beyond the bound is moved along the segment toward ``anchor`` (n,) (an admitted point:
        the search's best) to the farthest point of it the rule admits (bisection, ``rounds`` halvings of the
        segment); where ``anchor`` itself is beyond the bound, the candidates stay where they are (and are
        rejected by their limits)."""
        x = np.array(thetas, dtype=float)
        ok, lim = self.admits(x)
        beyond = ~ok
        anchor = np.asarray(anchor, dtype=float)
        if not beyond.any() or not self.admits(anchor[None])[0][0]:
            return x, beyond, lim
        idx = np.flatnonzero(beyond)
        step = x[idx] - anchor
        lo, hi = np.zeros(idx.size), np.ones(idx.size)  # lo: admitted, hi: beyond; every segment halved at once
        for _ in range(rounds):
            mid = 0.5 * (lo + hi)
            good = self.admits(anchor + mid[:, None] * step)[0]
            lo, hi = np.where(good, mid, lo), np.where(good, hi, mid)
        x[idx] = anchor + lo[:, None] * step
        lim[idx] = self.limits(x[idx])
        return x, beyond, lim


def step_rule(cfg, param: Parametrization, base, train: Sequence) -> StepRule:
    """The :class:`StepRule` of a run (:func:`rule_plants` of its training cases, its simulation settings)."""
    Q, R = cfg.start_Q()
    return StepRule(param, base, rule_plants(cfg, train), cfg.sim_config(), Q=Q, R=R)

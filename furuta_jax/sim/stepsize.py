"""The step the physics allows: a per-configuration rule for the step of long batched runs (maps).

The solvers' step-size rule (:meth:`furuta_jax.solvers.Solver.max_dt`) gives the largest step
for which RK4 stays stable, with the solver's safety factor, on the closed-loop rates it
samples (the upright equilibrium's Jacobian less the part integrated exactly). The rule
here takes that limit for every controller of the run, divides it by a further ``margin``
(default 2) for accuracy, caps it at ``MAX_AUTO_DT`` and at the smallest ``auto_dt_cap`` (s)
a controller class declares, and picks the largest step of ``LADDER`` below it that divides
the horizon (and, with sampled-data control, the sample period). The cap exists because
stability at the upright state says nothing about a switching term: the coupled SMC's sgn()
needs dt <= 1e-3 s for its labels (``experiments/coupled_smc_step.py``). With the paper's
NDO-SMC and varied plant the rule gives Lawson RK4 dt = 1e-2 s (the rule's limit is 5.4e-2 s)
and plain RK4 4e-5 s (limit 9.9e-5 s, the observer pole).

Validated for the NDO-SMC on the default map (128 x 128, 10 s): every label of a sub-grid
equal to RK4 at dt = 1e-5 (see BENCHMARKS.md, ``benchmarks`` task ``map_dt``; a unit test
checks labels on a small grid against a step 10x smaller).
"""

from __future__ import annotations

import math
from typing import Iterable

from furuta_jax.sim.member_steps import rule_limit
from furuta_jax.sim.simulation import SimConfig

__all__ = ["LADDER", "MAX_AUTO_DT", "AUTO_MARGIN", "auto_dt", "likely_dt"]

MAX_AUTO_DT = 1e-2
"""Largest step (s) the rule picks: 100 samples per second of the disturbance and of t_event."""
AUTO_MARGIN = 2.0
"""The rule's step is at most the stability limit divided by this (accuracy on top of stability)."""
LADDER = (1e-2, 5e-3, 4e-3, 2.5e-3, 2e-3, 1e-3, 5e-4, 4e-4, 2.5e-4, 2e-4, 1e-4, 5e-5, 4e-5, 2.5e-5, 2e-5, 1e-5,
          5e-6, 4e-6, 2.5e-6, 2e-6, 1e-6)
"""The candidate steps (s), largest first."""


def _divides(dt: float, span: float) -> bool:
    n = span / dt
    return abs(n - round(n)) < 1e-9 * max(n, 1.0)


def auto_dt(controllers: Iterable, params, solver: str = "lawson_rk4", t_final: float = 10.0, *,
            margin: float = AUTO_MARGIN, **config_kwargs) -> float:
    """The rule's step (s) for ``controllers`` on the plant ``params`` (a batch: on every plant of it).

    Args:
        controllers: the controllers the run simulates (the smallest limit and the smallest
            ``auto_dt_cap`` attribute count).
        params: the plant (:class:`~furuta_jax.model.params.FurutaParams`, scalar fields), or a
            batch of plants (fields (N,)): the stiffest decides.
        solver: ``"lawson_rk4"`` or ``"rk4"``.
        t_final: horizon (s); the step divides it.
        margin: the step is at most the rule's stability limit / margin (>= 1).
        config_kwargs: the rest of :class:`~furuta_jax.sim.simulation.SimConfig` (actuator,
            friction, sampling, ...); with ``sampling`` the step also divides its period.

    Raises ``ValueError`` if no step of ``LADDER`` fits.
    """
    if not (math.isfinite(margin) and margin >= 1.0):
        raise ValueError(f"margin must be finite and >= 1; got {margin!r}")
    controllers = list(controllers)
    limit, checked = None, None
    for dt, config in _candidates(t_final, solver, config_kwargs):
        if limit is None:  # the rule's limit does not depend on dt
            limit = min(rule_limit(c, params, config) for c in controllers)
            checked = min(limit / margin, _cap(controllers))
        if dt <= checked * (1 + 1e-12):
            return dt
    raise ValueError(f"dt: no step of {LADDER[-1]:g} s or more fits the step-size rule and divides t_final = {t_final:g} s")


def likely_dt(controllers: Iterable, solver: str = "lawson_rk4", t_final: float = 10.0, **config_kwargs) -> float | None:
    """:func:`auto_dt`'s step when the stability limit does not bind (limit / margin at or above the
    cap, as with the paper's plant and gains), found without the closed-loop Jacobian: the largest
    step of ``LADDER`` at most the cap that divides the horizon; ``None`` if none does. A guess
    (maps compile their program for it while the rule runs), never a replacement for the rule."""
    cap = _cap(list(controllers))
    for dt, _config in _candidates(t_final, solver, config_kwargs):
        if dt <= cap * (1 + 1e-12):
            return dt
    return None


def _cap(controllers: list) -> float:
    return min([MAX_AUTO_DT] + [getattr(c, "auto_dt_cap", MAX_AUTO_DT) for c in controllers])


def _candidates(t_final: float, solver: str, config_kwargs: dict):
    """(dt, its validated SimConfig) for each step of ``LADDER`` that divides the horizon, largest first."""
    for dt in LADDER:
        if not _divides(dt, t_final):
            continue
        try:
            config = SimConfig(t_final=float(t_final), dt=dt, solver=solver, **config_kwargs).validate()
        except ValueError:  # e.g. a sample period that is not a multiple of dt
            continue
        yield dt, config

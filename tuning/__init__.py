"""Gradient-based tuning of the NDO-SMC gains with optax (``furuta-jax tune``); installed as ``furuta_jax.tuning``.

- :mod:`furuta_jax.tuning.parametrization`: unconstrained coordinates (log gains, logistic gamma,
  sign-preserving log |K|, LQR weights) and the controller they build;
- :mod:`furuta_jax.tuning.cases`: seeded, disjoint training and held-out cases;
- :mod:`furuta_jax.tuning.objective`: the penalised mean-ITSE objective, jit-compiled once per shape
  (the submodule; its function of the same name is ``tuning.objective.objective``);
- :mod:`furuta_jax.tuning.config`: :class:`TuneConfig`, settings files and flags;
- :mod:`furuta_jax.tuning.loop` and :mod:`furuta_jax.tuning.checkpoint`: the optax loop (JSON-lines log,
  checkpoints, resume);
- :mod:`furuta_jax.tuning.design`: design coordinates (observer poles, sliding-motion poles) where every point is valid;
- :mod:`furuta_jax.tuning.search` (:mod:`~furuta_jax.tuning.search_config`, :mod:`~furuta_jax.tuning.stopping`):
  multi-start and CMA-ES searches on a batched objective, the trust region and the stopping rule;
- :mod:`furuta_jax.tuning.budget`: which training cases some candidate recovers at the torque limit;
- :mod:`furuta_jax.tuning.reductions`: mean, CVaR and smooth-max reductions of the per-case losses;
- :mod:`furuta_jax.tuning.rig_draws`: seeded rig draws per training case (friction spread, sensor-noise seeds);
- :mod:`furuta_jax.tuning.noise`: whether a tuned result beats the objective's noise (paired repeat evaluations);
- :mod:`furuta_jax.tuning.region`: a differentiable surrogate of the stabilized region (band around a map edge);
- :mod:`furuta_jax.tuning.report` and :mod:`furuta_jax.tuning.comparison`: ``tuned.json``, ``comparison.md`` and ``loss.png``;
- :mod:`furuta_jax.tuning.experiment`: the shared driver of ``experiments/tune_*.py`` (settings, ``--u-max`` variants).
"""

from furuta_jax.tuning.cases import CaseSpec, paper_cases, random_cases, training_and_heldout
from furuta_jax.tuning.objective import GRAD_MODES, TRACES, Aux, Cases, Problem, Weights, case_losses, make_problem, objective_value, \
    value_and_grad
from furuta_jax.tuning.config import OPTIMIZERS, SCHEDULES, TuneConfig, load_config
from furuta_jax.tuning.loop import TuneResult, make_optimizer, tune
from furuta_jax.tuning.rig_draws import RigDraws, RigDrawSpec, draw_rig
from furuta_jax.tuning.parametrization import GAINS, GROUPS, Parametrization, build_controller, expand_names, from_unconstrained, \
    gains_of, to_unconstrained

__all__ = [
    "CaseSpec", "paper_cases", "random_cases", "training_and_heldout",
    "GRAD_MODES", "TRACES", "Aux", "Cases", "Problem", "Weights", "case_losses", "make_problem", "objective_value",
    "value_and_grad",
    "OPTIMIZERS", "SCHEDULES", "TuneConfig", "TuneResult", "load_config", "make_optimizer", "tune",
    "GAINS", "GROUPS", "Parametrization", "build_controller", "expand_names", "from_unconstrained", "gains_of",
    "to_unconstrained", "RigDraws", "RigDrawSpec", "draw_rig",
]

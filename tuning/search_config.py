"""Settings of the search strategy and its stopping rule (fields of :class:`tuning.config.TuneConfig`).

- ``space``: ``"design"`` (:mod:`tuning.design`: observer and sliding poles; the default) or
  ``"gains"`` (the gains themselves: log, log-odds, signed log);
- ``search``: one of :data:`SEARCHES` (:mod:`tuning.search`); ``starts``: the batch of one
  compiled program (the multi-start's starts, CMA-ES's population; >= 2 for those);
  ``sigma``: the spread of the starts / CMA-ES's initial step (> 0, theta units: log gains);
- the stopping rule (:mod:`tuning.stopping`): ``tol`` (relative improvement of the best loss
  over ``window`` steps below which the run has converged), ``patience`` (steps without a new
  best after which it has stalled), ``max_rollouts`` and ``max_seconds`` (budgets besides
  ``steps``; 0: none);
- ``classify``: with a torque limit, sort the training cases into those some candidate
  recovers at that limit and those none does (:mod:`tuning.budget`) and tune on the first.
"""

from __future__ import annotations

import math

__all__ = ["SEARCHES", "SEARCH_DEFAULTS", "STORED_SEARCH", "STORED_SPACE", "ALWAYS_STORED", "RESUMABLE_SEARCHES",
           "check_search"]

SEARCHES = ("adam", "multistart", "cmaes", "cmaes+adam")
"""Search strategies: one Adam run, a batch of Adam runs from spread starts, CMA-ES, CMA-ES then Adam."""
SEARCH_DEFAULTS = {"space": "design", "search": "multistart", "starts": 8, "sigma": 0.5, "tol": 0.0, "window": 20,
                   "patience": 0, "max_rollouts": 0, "max_seconds": 0.0, "classify": False}
"""Defaults of the search settings; a setting at its default stays out of config.json and the run's
fingerprint, except those of :data:`ALWAYS_STORED`: config.json always names them, and the fingerprint
leaves out :data:`STORED_SEARCH` and :data:`STORED_SPACE` instead (runs made before these defaults keep
their fingerprints)."""
STORED_SEARCH = "adam"
"""The search of a stored configuration without a ``search`` key (the one search there was before it)."""
STORED_SPACE = "gains"
"""The space of a stored configuration without a ``space`` key (the default before ``design`` won the
search comparison, ``experiments/search_compare.py``)."""
ALWAYS_STORED = {"search": STORED_SEARCH, "space": STORED_SPACE}
"""Settings config.json always names, with the value a stored configuration without the key was run with."""
RESUMABLE_SEARCHES = ("adam",)
"""Searches that write checkpoints and can be resumed (the batched ones are short and start again)."""


def _number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _integer(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, int)


def check_search(cfg) -> None:
    """Raise ``ValueError`` naming the first bad search setting of ``cfg``."""
    from furuta_jax.tuning.parametrization import SPACES

    if cfg.space not in SPACES:
        raise ValueError(f"space must be one of {list(SPACES)}; got {cfg.space!r}")
    if cfg.search not in SEARCHES:
        raise ValueError(f"search must be one of {list(SEARCHES)}; got {cfg.search!r}")
    if not _integer(cfg.starts) or not 1 <= cfg.starts <= 256:
        raise ValueError(f"starts must be an integer in [1, 256]; got {cfg.starts!r}")
    if cfg.search != "adam" and cfg.starts < 2:
        raise ValueError(f"starts must be >= 2 with search {cfg.search!r}; got {cfg.starts}")
    for key in ("sigma",):
        if not _number(getattr(cfg, key)) or not getattr(cfg, key) > 0:
            raise ValueError(f"{key} must be a finite number > 0; got {getattr(cfg, key)!r}")
    if not _number(cfg.tol) or not 0 <= cfg.tol < 1:
        raise ValueError(f"tol must be in [0, 1) (0: no convergence test); got {cfg.tol!r}")
    for key in ("window", "patience", "max_rollouts"):
        if not _integer(getattr(cfg, key)) or getattr(cfg, key) < (1 if key == "window" else 0):
            raise ValueError(f"{key} must be an integer >= {1 if key == 'window' else 0}; got {getattr(cfg, key)!r}")
    if not _number(cfg.max_seconds) or cfg.max_seconds < 0:
        raise ValueError(f"max_seconds must be a number >= 0 (0: no limit); got {cfg.max_seconds!r}")
    if not isinstance(cfg.classify, bool):
        raise ValueError(f"classify must be true or false; got {cfg.classify!r}")

"""Checks of a solver step against a controller and plant: the step-size rule and known inaccuracies.

:func:`check_step` raises when ``config.dt`` breaks the solver's step-size rule (the solver must
stay stable on the closed-loop rates at the upright state it samples, see
:meth:`furuta_jax.solvers.Solver.max_dt`); :func:`accuracy_warning` names solver and controller
pairs that run but are known to be inaccurate. :mod:`furuta_jax.sim.simulation` calls both once per
concrete input.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np

from furuta_jax._internal.pytree import is_concrete
from furuta_jax.sim.closed_loop import closed_loop_jacobian
from furuta_jax.sim.limit_store import read_limit, write_limit
from furuta_jax.solvers import RK4

if TYPE_CHECKING:
    from furuta_jax.model.params import FurutaParams
    from furuta_jax.sim.config import SimConfig

__all__ = ["check_step", "step_limit", "AccuracyWarning", "accuracy_warning"]

_STEP_CHECKED: dict = {}
"""Fingerprints of the (controller, plant, config) triples that passed :func:`check_step`."""
_STEP_CHECKED_MAX = 256


def _fingerprint(tree):
    """A hashable key of a concrete pytree: its structure (static fields included) and leaf bytes."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    arrays = [np.asarray(leaf) for leaf in leaves]
    return treedef, tuple((a.dtype.str, a.shape, a.tobytes()) for a in arrays)


def check_step(controller, params: FurutaParams, config: SimConfig) -> None:
    """Raise ``ValueError`` if ``config.dt`` breaks the solver's step-size rule for this
    controller on this plant; a batch of plants (fields of shape (N,)) is checked on every
    distinct plant, the stiffest decides (:func:`furuta_jax.sim.member_steps.check_members`).

    A triple that passed is remembered (by value), so repeated calls of :func:`simulate` with
    the same inputs skip the Jacobian and its eigenvalues."""
    from furuta_jax.sim.member_steps import check_members, distinct_plants
    from furuta_jax.sim.simulation import check_types

    check_types(controller, params, config)
    if not (is_concrete(controller, params)):
        return

    try:
        key = _fingerprint((controller, params, config))
        hash(key)
    except TypeError:  # an unhashable static field: check every time
        key = None
    if key is not None and key in _STEP_CHECKED:
        return
    # Concrete inputs inside someone's jax.jit (simulate traced with the controller and plant closed
    # over): the Jacobian and the observer matrix are evaluated now, not traced. Outside a trace the
    # context is left off: under it every constant operation of the Jacobian's trace would run op by
    # op, each a small compiled program (a second of a fresh process's start-up).
    with _eager_under_trace():
        if distinct_plants(params)[0].shape[0] == 1:  # one plant: its limit may be stored
            _check_step(controller, jax.tree_util.tree_map(lambda a: np.asarray(a).reshape(-1)[0], params), config)
        else:
            check_members(controller, params, config)
    if key is not None:
        if len(_STEP_CHECKED) >= _STEP_CHECKED_MAX:
            _STEP_CHECKED.pop(next(iter(_STEP_CHECKED)))
        _STEP_CHECKED[key] = True


def _eager_under_trace():
    """``jax.ensure_compile_time_eval()`` while a trace is active, else no context at all."""
    try:
        from jax._src.core import trace_state_clean
    except ImportError:  # a JAX without it: always evaluate eagerly (as before; slower)
        return jax.ensure_compile_time_eval()
    return contextlib.nullcontext() if trace_state_clean() else jax.ensure_compile_time_eval()


@functools.lru_cache(maxsize=1)
def _code_version() -> str:
    """A digest of this package's source files and the JAX version: a stored limit is reused only
    by the code that computed it."""
    digest = hashlib.sha256(jax.__version__.encode())
    for path in sorted(Path(__file__).resolve().parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _stored_limit_path(controller, plant, config) -> tuple[Path, str] | None:
    """Where the limit of these inputs is stored, and its key (a digest of their values and the code)."""
    folder = jax.config.jax_compilation_cache_dir
    if not folder:
        return None
    key = hashlib.sha256((repr(_fingerprint((controller, plant, config))) + _code_version()).encode()).hexdigest()
    return Path(folder) / "furuta_jax_step_limits" / f"{key}.json", key


def step_limit(controller, plant, config: SimConfig) -> float:
    """The largest step (s) the solver's step-size rule allows for this controller on this
    (scalar) plant with ``config``'s actuator, friction, backlash and sampling (``config.dt`` is not
    used); ``inf`` where the Jacobian is not finite (nothing to size the step by).

    With a persistent compilation cache on (``jax_compilation_cache_dir``, as the CLI sets it)
    the limit is stored beside the compiled programs, keyed by the inputs' values and this
    package's code, so a later process skips tracing the Jacobian; a stored limit that is not intact
    (edited, of another key, not finite and > 0) is computed again."""
    stored = _stored_limit_path(controller, plant, config) if is_concrete(controller, plant) else None
    if stored is not None:  # believed only when intact (furuta_jax.sim.limit_store)
        limit = read_limit(*stored)
        if limit is not None:
            return limit
    limit = _step_limit(controller, plant, config)
    if stored is not None:
        write_limit(*stored, limit)
    return limit


def _step_limit(controller, plant, config: SimConfig) -> float:
    solver = config.solver
    if config.sampling is not None:  # only the plant is integrated between samples, by RK4
        from furuta_jax.sim.sampled import _Hold

        controller, solver = _Hold(), RK4(config.dt)
    jacobian = closed_loop_jacobian(controller, plant, config.actuator, config.friction, config.backlash)
    if not np.all(np.isfinite(jacobian)):
        return np.inf
    return float(solver.max_dt(controller, jacobian))


def _check_step(controller, plant, config: SimConfig) -> None:
    solver = config.solver if config.sampling is None else RK4(config.dt)
    limit = step_limit(controller, plant, config)
    if config.dt > limit:
        bound = f" and |rate| dt <= {solver.accuracy_reach:g} on the fastest (accuracy)" if solver.accuracy_reach else ""
        raise ValueError(f"dt must be at most {limit:.3g} s for the {solver.name} solver with this "
                         f"controller and plant (step-size rule: RK4 stable on the closed-loop rates it samples{bound}); "
                         f"got dt = {config.dt:g} s")


class AccuracyWarning(UserWarning):
    """A solver and controller pair that runs but is known to be inaccurate (see :func:`accuracy_warning`)."""


def accuracy_warning(controller, config: SimConfig) -> str | None:
    """Why ``config``'s solver is not accurate for ``controller``, or None.

    The solver knows (:meth:`furuta_jax.solvers.Solver.accuracy_warning`; e.g. Lawson RK4 with
    the NDO-SMC's ``compensation="as_printed"``). Sampled-data runs are not affected (the
    controller is updated at the samples, only the plant is integrated).
    """
    from furuta_jax.controllers.base import Controller
    from furuta_jax.sim.config import SimConfig

    if not isinstance(controller, Controller) or not isinstance(config, SimConfig):
        bad = ("controller", controller, "a Controller") if not isinstance(controller, Controller) else ("config", config, "a SimConfig")
        raise ValueError(f"{bad[0]} must be {bad[2]}; got {type(bad[1]).__name__}")
    return config.solver.accuracy_warning(controller) if config.sampling is None else None

"""Fixed-step integrators of the closed loop, each an object that owns its step and its step-size rule.

- :mod:`~furuta_jax.solvers.base`: the :class:`Solver` base class and the step-size rule;
- :mod:`~furuta_jax.solvers.rk4`: :class:`RK4`, the reference;
- :mod:`~furuta_jax.solvers.lawson`: :class:`LawsonRK4`, the observer integrated exactly.

A new integrator is one file with a :class:`Solver` subclass, added to :data:`SOLVERS`
(or passed as an object to :class:`~furuta_jax.SimConfig`).
"""

from __future__ import annotations

from furuta_jax.solvers.base import DEFAULT_DT, FAST_DT, Solver, _largest_stable_dt, rk4_stable  # noqa: F401
from furuta_jax.solvers.lawson import LawsonRK4
from furuta_jax.solvers.rk4 import RK4

__all__ = ["Solver", "RK4", "LawsonRK4", "SOLVERS", "solver_named", "rk4_stable", "DEFAULT_DT", "FAST_DT"]


SOLVERS = {"rk4": RK4, "lawson_rk4": LawsonRK4}
"""Solver classes by name (the CLI's ``--solver``)."""


def solver_named(name: str, dt: float | None = None) -> Solver:
    """A solver by name (``"rk4"`` or ``"lawson_rk4"``) with step ``dt`` (None: its default)."""
    if not isinstance(name, str) or name not in SOLVERS:
        raise ValueError(f"solver must be one of {list(SOLVERS)}; got {name!r}")
    cls = SOLVERS[name]
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float)) and not hasattr(dt, "__float__")):
        raise ValueError(f"dt must be a number (s); got {type(dt).__name__}")
    return cls() if dt is None else cls(dt=float(dt))

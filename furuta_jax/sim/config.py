"""The settings of a simulation: :class:`SimConfig` (horizon, step, solver, disturbance, rig parts, status criteria)."""

from __future__ import annotations

import dataclasses

import numpy as np

from furuta_jax._internal.pytree import check, pytree_dataclass, static_field
from furuta_jax.disturbances import Disturbance, Sinusoids
from furuta_jax.rig.actuator import Actuator
from furuta_jax.rig.backlash import Backlash
from furuta_jax.rig.friction import Friction
from furuta_jax.rig.sensors import Sampling
from furuta_jax.sim.closed_loop import rig_size
from furuta_jax.solvers import RK4, SOLVERS, Solver, solver_named
from furuta_jax.status import StatusCriteria

__all__ = ["SimConfig", "MAX_STEPS"]

MAX_STEPS = 2**31 - 1
"""Most steps one run may take (the loop counter is a 32-bit integer)."""
BLOCK_FACTOR = 0.35
"""Chunk of the default schedule in units of sqrt(n_steps) (see :meth:`SimConfig.block_steps`)."""
BLOCK_MIN = 16



@pytree_dataclass
class SimConfig:
    """Simulation settings.

    Attributes:
        t_final: horizon (s), static; t_final / dt must be an integer.
        solver: the integrator with its step (:class:`~furuta_jax.solvers.RK4` by default,
            dt = 5e-5 s). ``SimConfig(solver="lawson_rk4", dt=1e-3)`` names one instead.
        save_every: record the trajectory every this many steps (``None``: no trajectory).
        chunk: steps per inner loop when no trajectory is recorded, the unit of reverse mode's
            checkpoints (``None``, the default: :meth:`block_steps` picks it from the number of steps).
            A gradient keeps one carry per chunk and one chunk's intermediates at a time.
        checkpoint: also rematerialise each step within a chunk in reverse mode (least memory: one
            carry per step of a chunk, not its intermediates; measured at 1.2x-1.4x the default schedule's
            time, with or without the ``furuta-jax`` command's XLA:CPU loop option; the values are the same).
        early_exit: stop at the end of a chunk once the trajectory (under ``vmap``: every
            trajectory of the batch) has had its event; results are the same. Forward only
            (a ``while_loop``; ignored with ``save_every``).
        disturbance: external disturbances (:class:`~furuta_jax.disturbances.Disturbance`;
            the paper's sinusoids by default).
        criteria: status criteria (:class:`~furuta_jax.status.StatusCriteria`).
        actuator: torque limit, slew rate, motor (:class:`~furuta_jax.rig.actuator.Actuator`; default: none).
        friction: joint friction of the plant (:class:`~furuta_jax.rig.friction.Friction`; default: none).
        sampling: sampled-data control (:class:`~furuta_jax.sim.sampled.Sampling`: controller and
            observer at Ts with a zero-order hold, sensors); ``None``: continuous control.
        backlash: gear backlash between the actuator and the arm
            (:class:`~furuta_jax.rig.backlash.Backlash`); ``None`` (default): none.
    """

    t_final: float = static_field(default=20.0)
    solver: Solver = RK4()
    save_every: int | None = static_field(default=None)
    chunk: int | None = static_field(default=None)
    checkpoint: bool = static_field(default=False)
    early_exit: bool = static_field(default=False)
    disturbance: Disturbance = Sinusoids()
    criteria: StatusCriteria = StatusCriteria()
    actuator: Actuator = Actuator()
    friction: Friction = Friction()
    sampling: Sampling | None = None
    backlash: Backlash | None = None

    def __init__(self, t_final: float = 20.0, solver: Solver | str | None = None, *, dt: float | None = None,
                 save_every: int | None = None, chunk: int | None = None, checkpoint: bool = False, early_exit: bool = False,
                 disturbance: Disturbance | None = None, criteria: StatusCriteria | None = None,
                 actuator: Actuator | None = None, friction: Friction | None = None, sampling: Sampling | None = None,
                 backlash: Backlash | None = None):
        for name, value in (("t_final", t_final), ("dt", dt)):
            if value is not None and (isinstance(value, (bool, str)) or not isinstance(value, (int, float, np.integer, np.floating))):
                raise ValueError(f"{name} must be a number (s); got {value!r}")
        if solver is None or isinstance(solver, str):
            solver = solver_named(solver or "rk4", dt)
        elif not isinstance(solver, Solver):
            raise ValueError(f"solver must be a Solver (RK4, LawsonRK4) or one of {list(SOLVERS)}; got {solver!r}")
        elif dt is not None and float(dt) != solver.dt:
            solver = dataclasses.replace(solver, dt=float(dt))  # its other fields (the stage form) kept
        values = dict(t_final=t_final, solver=solver, save_every=save_every, chunk=chunk, checkpoint=checkpoint,
                      early_exit=early_exit, disturbance=Sinusoids() if disturbance is None else disturbance,
                      criteria=StatusCriteria() if criteria is None else criteria,
                      actuator=Actuator() if actuator is None else actuator, friction=Friction() if friction is None else friction,
                      sampling=sampling, backlash=backlash)
        for name, value in values.items():
            object.__setattr__(self, name, value)
        for name, cls, kind in (("disturbance", Disturbance, "a Disturbance"), ("actuator", Actuator, "an Actuator"),
                                ("criteria", StatusCriteria, "a StatusCriteria"), ("solver", Solver, "a Solver"),
                                ("friction", Friction, "a Friction"), ("sampling", (Sampling, type(None)), "a Sampling or None"),
                                ("backlash", (Backlash, type(None)), "a Backlash or None")):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name} must be {kind}; got {type(getattr(self, name)).__name__}")

    @classmethod
    def fast(cls, **kwargs) -> "SimConfig":
        """Lawson RK4 at dt = 1e-3 s: ~50x fewer steps than the RK4 reference.

        With the default NDO-SMC (printed gains, consistent compensation) Table 1 metrics
        agree with the reference to ~1e-5 relative. Not accurate with
        ``compensation="as_printed"``, whose control feeds the fast observer error back
        through u (its step-size rule then asks for a much smaller dt).
        """
        kwargs.setdefault("solver", "lawson_rk4")
        return cls(**kwargs)

    @property
    def dt(self) -> float:
        """The solver's step (s)."""
        return self.solver.dt

    @property
    def n_steps(self) -> int:
        return int(round(self.t_final / self.dt))

    def validate(self) -> "SimConfig":
        """Raise ``ValueError`` naming the first setting outside its range."""
        check("t_final", self.t_final, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (s)")
        self.solver.validate()
        check("dt", self.dt, self.dt <= self.t_final, f"at most t_final = {self.t_final:g} s")
        n = self.t_final / self.dt
        check("t_final", self.t_final, n <= MAX_STEPS, f"at most {MAX_STEPS} steps of dt = {self.dt:g} s")
        check("dt", self.dt, abs(n - round(n)) < 1e-6 * max(n, 1.0), f"a divisor of t_final = {self.t_final:g} s")
        if self.save_every is not None:
            check("save_every", self.save_every, isinstance(self.save_every, int) and self.save_every >= 1, "an integer >= 1 (steps)")
        if self.chunk is not None:
            check("chunk", self.chunk, isinstance(self.chunk, int) and self.chunk >= 1, "an integer >= 1 (steps) or None")
        self.disturbance.validate()
        self.actuator.validate()
        self.friction.validate()
        if self.sampling is not None:
            self.sampling.validate(self.dt, self.t_final)
        if self.backlash is not None:
            self.backlash.validate()
        return self

    def block_steps(self) -> int:
        """Steps per chunk: ``chunk`` if given, else about BLOCK_FACTOR * sqrt(n_steps) (at least
        BLOCK_MIN): reverse mode's sqrt schedule (memory ~ n_steps / B carries + B steps'
        intermediates), the factor chosen by measurement (BENCHMARKS.md). A divisor of n_steps
        within a factor 2 of that is taken where there is one: no remainder loop, so the step is
        compiled once."""
        if self.chunk is not None:
            return self.chunk
        n = self.n_steps
        target = max(BLOCK_MIN, BLOCK_FACTOR * np.sqrt(n))
        if target >= n:
            return n
        divisors = [d for d in range(max(1, int(target / 2)), int(2 * target) + 1) if n % d == 0]
        return min(divisors, key=lambda d: abs(np.log(d / target))) if divisors else int(round(target))

    @property
    def rig_size(self) -> int:
        """m, the rig parts' states in the closed-loop state (the slew-limited drive's, the gear's)."""
        return rig_size(self.actuator, self.backlash)

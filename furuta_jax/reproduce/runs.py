"""The simulations behind ``furuta-jax reproduce``, batched into a few compiled calls.

Every run of the report (Table 1 with and without the disturbances, the interpretation
sensitivity, the J2-closure sensitivity, both sliding surfaces, Table 1 at the stated
budget) is a :class:`Case`. Cases that share a controller type, its static modes and a
solver are stacked along one batch axis (controller gains, plant and initial state per
case) and simulated by one :func:`~furuta_jax.sim.simulation.simulate_batch` call; the calls
run side by side, one per CPU device. Solvers (the fast plan, ``ReproduceOptions.reference``
off): Lawson RK4 at 1e-3 s for the NDO-SMC with the consistent or unweighted compensation
and for the LQR; RK4 at :data:`AS_PRINTED_DT` for ``compensation="as_printed"`` (Lawson is
6-32 % off there); RK4 at :data:`COUPLED_DT` for the coupled SMC (its sgn() chatter makes
the error of a step about proportional to it); sampled runs integrate the plant by RK4 at
the sample period or less.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
from typing import Any, Callable, Hashable, NamedTuple

import jax
import numpy as np

from furuta_jax.model import paper
from furuta_jax._internal.pytree import pytree_dataclass
from furuta_jax.controllers import NdoSmc, Switched
from furuta_jax.sim.metrics import result_records
from furuta_jax.model.params import FurutaParams
from furuta_jax.rig import RigSettings
from furuta_jax.sim.simulation import DEFAULT_DT, FAST_DT, SimConfig, simulate_batch, validate_inputs
from furuta_jax.solvers import solver_named

__all__ = ["Case", "run_cases", "solver_plan", "stack_results", "error_coordinates", "BUDGET", "BUDGET_NOISE_STD", "budget_rig",
           "COUPLED_DT", "AS_PRINTED_DT", "SAMPLED_DT", "TOLERANCE", "BUDGET_TOLERANCE", "IC_NAMES", "rows", "by_controller",
           "sensitivity_rows", "j2_rows", "resampled"]

COUPLED_DT = 1e-4
"""RK4 step of the coupled SMC in the fast plan (s): its Table 1 indices are within 8.5e-4 of
the reference at 5e-5 s (1.5e-2 at 1e-3 s, 3.1e-3 at 2.5e-4 s; measured on IC-(1), 20 s)."""
AS_PRINTED_DT = 8e-5
"""RK4 step for ``compensation="as_printed"`` in the fast plan (s): below the 9.9e-5 s limit of the
observer's -28000 rad/s pole; its Table 1 indices are within 1.1e-7 of RK4 at 5e-5 s (IC-(1), IC-(2),
20 s), while Lawson RK4 is 6.4 % and 32 % off at 1e-3 s and still 0.07 % and 0.5 % off at 1e-4 s."""
SAMPLED_DT = 1e-3
"""Largest plant step of sampled-data runs in the fast plan (s; a divisor of the sample period is used)."""
BUDGET_NOISE_STD = 2.0 * math.pi / 4096
"""Noise std of the budget runs (rad): one count of a 4096-count encoder, 1.53e-3 rad."""
BUDGET = RigSettings(u_max=2.0, ts=1e-3, encoder_counts=4096, noise_std=BUDGET_NOISE_STD, noise_seed=0)
"""The stated budget of the report: 2 N m, 1 ms sampling, 4096 counts per revolution, noise on."""
TOLERANCE = {"ndo_smc": 1e-3, "coupled_smc": 2e-3, "lqr": 1e-4}
"""Largest relative difference of a Table 1 index (IAE, ITAE, ISE, ITSE of phi1 and phi2) of the
fast plan from the RK4 reference, per controller (tests/test_reproduce_fast.py checks it)."""
BUDGET_TOLERANCE = {"ndo_smc": 7e-3, "coupled_smc": 0.12, "lqr": 3e-4}
"""Largest relative difference of a budget Table 1 index (20 s, stabilized runs) from the reference.
Measured (``python -m experiments.reproduce_timing --reference``, ``experiments/results/reproduce_timing.json``):
1.9e-3, 0.114 and 1.5e-4. The sampled runs round encoder readings and the coupled SMC switches
sgn() at each sample, so tiny differences of the plant step grow: rounding alone moves the NDO-SMC's
figure (6.1e-3 before the observer's discretisation took its closed form), hence the margin; a finer
plant step does not shrink it (2.5e-4 s gave 3.6e-3, 4.6e-2, 2.3e-4 in an earlier measurement, and
the coupled SMC's IC-(1) then ended unsettled instead of stabilized)."""
IC_NAMES = ("IC1", "IC2")
"""The paper's initial conditions, in the order of every table."""
_EXIT_BATCH = 6
"""Batch size of the groups run without trajectories: under ``vmap`` early exit waits for the
whole batch, so small batches let the runs that fail at once (swapped gains with the printed
compensation, 6 cases) end early."""
_SWAP = np.array([1, 0, 3, 2])  # p of the swapped assignment read as the printed one


@pytree_dataclass
class _Blend(NdoSmc):
    """NDO-SMC with the consistent (w = 0) or unweighted (w = 1) compensation as a leaf, so
    both forms share one compiled run (``assignment`` "as_printed"; swapped gains go in ``p``)."""

    w: Any = 0.0

    def compensation_term(self, xc):
        consistent = self.K[1] * xc[1] + self.K[3] * xc[3]
        return consistent + self.w * (xc[1] + xc[3] - consistent)


@dataclasses.dataclass(frozen=True)
class Case:
    """One run of the report.

    Attributes:
        key: the case's name in the results (hashable). name: registered controller name.
        controller: the controller. z0: (4,) initial state (rad, rad/s).
        plant: the simulated plant. disturbance_scale: multiplier of the configured disturbance (0 or 1).
        budget: simulate with :data:`BUDGET` (on top of the run's rig) instead of the run's rig.
        record: the trajectory is needed (figures, late arm angle). A group with no such case
            runs without recording, with early exit, in batches of :data:`_EXIT_BATCH`.
        record_every: record every this many steps instead of every ``record_dt`` (the phase
            portraits); a group records at the finest any of its cases asks for.
    """

    key: Hashable
    name: str
    controller: Any
    z0: np.ndarray
    plant: FurutaParams
    disturbance_scale: float = 1.0
    budget: bool = False
    record: bool = True
    record_every: int | None = None


def initial_states() -> np.ndarray:
    """IC-(1), IC-(2) of the paper, (2, 4)."""
    return np.stack([paper.INITIAL_CONDITIONS[k] for k in IC_NAMES])


def solver_plan(name: str, compensation: str | None, solver: str | None, dt: float | None, reference: bool):
    """(solver name, dt in s) of a controller's runs: the reference, an explicit choice, or the fast plan."""
    if reference:
        if solver not in (None, "rk4"):
            raise ValueError(f"--reference is the RK4 reference; it conflicts with --solver {solver} (give one of them)")
        return "rk4", dt or DEFAULT_DT
    if solver is not None or dt is not None:  # one integrator for every run (rk4 unless named)
        solver = solver or "rk4"
        return solver, dt or solver_named(solver).dt
    if name == "coupled_smc":
        return "rk4", COUPLED_DT
    if name == "ndo_smc" and compensation == "as_printed":
        return "rk4", AS_PRINTED_DT
    return "lawson_rk4", FAST_DT


def _canonical(case: Case):
    """The controller in its batchable form (NDO-SMC: assignment in p, compensation in w)."""
    c = case.controller
    if not isinstance(c, NdoSmc):
        return c
    p = np.asarray(c.p)[_SWAP] if c.assignment == "swapped" else np.asarray(c.p)
    fields = {f: getattr(c, f) for f in ("K", "A", "B", "c1", "c2", "gamma", "Omega")}
    if c.compensation == "as_printed":
        return NdoSmc(p=p, assignment="as_printed", compensation="as_printed", **fields)
    return _Blend(p=p, w=float(c.compensation == "unweighted"), **fields)


def budget_rig(rig: RigSettings) -> RigSettings:
    """The rig of the budget runs: ``rig`` with the torque limit, sample period, encoder and noise of :data:`BUDGET`."""
    return dataclasses.replace(rig, **{k: getattr(BUDGET, k) for k in ("u_max", "ts", "encoder_counts", "noise_std",
                                                                       "noise_seed")})


def _plan(opts, case: Case):
    """(rig, solver name, dt) of a case: the budget's rig or the run's, and the step of the plan."""
    rig = budget_rig(opts.rig) if case.budget else opts.rig
    compensation = getattr(case.controller, "compensation", None)
    solver, dt = solver_plan(case.name, compensation, opts.solver, opts.dt, opts.reference)
    if rig.ts is not None:
        solver = "rk4"  # sampled: only the plant is integrated, by RK4 (one program for every law)
        if not opts.reference and opts.dt is None:
            dt = rig.ts / math.ceil(rig.ts / SAMPLED_DT - 1e-9)
    return rig, solver, dt


def _group_key(opts, case: Case) -> tuple:
    # Built-in laws with the same simulation settings share one program (as one Switched law).
    _, solver, dt = _plan(opts, case)
    return (case.budget, solver, dt) + (() if case.name in ("ndo_smc", "coupled_smc", "lqr") else (f"user:{case.name}",))


def _switched(controllers: list) -> list:
    """The controllers as they are if they share one structure, else each as a :class:`Switched`
    over one law of every structure (its own, the others the first of theirs) with its index."""
    kinds: dict = {}
    for c in controllers:
        kinds.setdefault(jax.tree_util.tree_structure(c), c)
    if len(kinds) == 1:
        return controllers
    order = list(kinds)
    out = []
    for c in controllers:
        i = order.index(jax.tree_util.tree_structure(c))
        out.append(Switched(tuple(c if j == i else kinds[k] for j, k in enumerate(order)), index=float(i)))
    return out


def _own_state(result, controller):
    """A case's result with the trajectory's controller state its own law's (a :class:`Switched` run)."""
    if not isinstance(controller, Switched) or result.trajectory is None:
        return result
    tr = result.trajectory
    return result._replace(trajectory=tr._replace(xc=controller.law_state(tr.xc, int(controller.index))))


def _stack(trees):  # NumPy: a JAX stack per leaf would compile a program each
    return jax.tree_util.tree_map(lambda *leaves: np.stack([np.asarray(v, float) for v in leaves]), *trees)


def _config(opts, case: Case, record_dt: float | None, every: int | None = None) -> SimConfig:
    rig, solver, dt = _plan(opts, case)
    rig.validate(dt=dt, t_final=opts.t_final)
    if record_dt is None:  # no trajectory: stop once every member of the batch has failed
        return SimConfig(t_final=opts.t_final, dt=dt, solver=solver, early_exit=True, **rig.sim_kwargs()).validate()
    save_every = every or max(1, int(round(record_dt / dt)))
    return SimConfig(t_final=opts.t_final, dt=dt, solver=solver, save_every=save_every, **rig.sim_kwargs()).validate()


def _to_numpy(result):
    return jax.tree_util.tree_map(np.asarray, result)


class _Batch(NamedTuple):
    """One simulate_batch call: its (case, controller) pairs and the stacked inputs (padded lanes included)."""

    members: list
    controllers: Any
    plants: FurutaParams
    z0: np.ndarray
    disturbance_scale: np.ndarray
    config: SimConfig
    axes: Any

    def check(self) -> None:
        """Raise ``ValueError`` for bad inputs (:func:`~furuta_jax.sim.simulation.validate_inputs`)."""
        validate_inputs(self.controllers, self.plants, self.z0, self.config, self.axes)


def _batches(members, opts) -> list[_Batch]:
    """The simulate_batch calls of one group; ``members``: the group's (case, controller) pairs."""
    record = any(c.record for c, _ in members)
    every = min((c.record_every for c, _ in members if c.record_every), default=None)
    config = _config(opts, members[0][0], opts.record_dt if record else None, every)
    size = len(members) if record else _EXIT_BATCH
    out = []
    for start in range(0, len(members), size):
        part = members[start:start + size]
        cases_, controllers = zip(*(part + [part[-1]] * (size - len(part))))  # equal sizes: one program
        stacked = _stack(controllers)
        out.append(_Batch(part, stacked, _stack([c.plant for c in cases_]),
                          np.stack([np.asarray(c.z0, float) for c in cases_]), np.array([c.disturbance_scale for c in cases_]),
                          config, jax.tree_util.tree_map(lambda _: 0, stacked)))
    return out


class PendingRuns:
    """The batched calls of :func:`start_cases`, running on worker threads (one more than devices).

    :meth:`get` blocks only for the calls that hold the asked-for cases, so a caller can draw
    from finished runs while the others still compile and run; :meth:`all` waits for every call.
    """

    def __init__(self, cases: list[Case], futures: list[tuple[set, concurrent.futures.Future]], pool):
        self._order = [c.key for c in cases]
        self._futures = futures
        self._pool = pool
        self._done: dict[Hashable, Any] = {}

    def get(self, keys) -> dict[Hashable, Any]:
        """{key: SimResult} of the cases ``keys`` (NumPy leaves, no batch axis)."""
        keys = set(keys)
        for members, future in self._futures:
            if members & keys:
                self._done.update(future.result())
        return {k: self._done[k] for k in self._order if k in keys}

    def all(self) -> dict[Hashable, Any]:
        """Every case's result, in the order of the cases; shuts the worker threads down."""
        try:
            return self.get(self._order)
        finally:
            self._pool.shutdown(wait=True)


def start_cases(cases: list[Case], opts, *, log: Callable[[str], None] | None = None,
                before_run: Callable[[], None] | None = None, first: Callable[[Case], bool] | None = None) -> PendingRuns:
    """Check every group's inputs on worker threads; once all passed, call ``before_run()`` and
    let the batched calls run (else raise the first group's ``ValueError``, naming the setting,
    e.g. a step the solver's rule rejects). The groups holding a case for which ``first(case)``
    is true run first, then the largest."""
    groups: dict[tuple, list[tuple[Case, Any]]] = {}
    for case in cases:
        groups.setdefault(_group_key(opts, case), []).append(case)
    groups = {k: list(zip(m, _switched([_canonical(c) for c in m]))) for k, m in groups.items()}
    urgent = first or (lambda _c: False)
    members = sorted(groups.values(), key=lambda m: (not any(urgent(c) for c, _ in m), -len(m)))
    order = [_batches(m, opts) for m in members]
    devices = jax.devices()

    def run(i, batches):
        if not all(c.exception() is None for c in checks):  # a group's inputs are bad: nothing runs
            return {}
        out = {}
        with jax.default_device(devices[i % len(devices)]):
            for b in batches:
                result = _to_numpy(simulate_batch(b.controllers, b.plants, b.z0, b.config, disturbance_scale=b.disturbance_scale,
                                                  controller_axes=b.axes))
                for j, (c, controller) in enumerate(b.members):
                    out[c.key] = _own_state(jax.tree_util.tree_map(lambda a, j=j: a[j], result), controller)
        return out

    # One worker more than devices: a call that is tracing (Python) leaves a core to the others'
    # compilation and runs. The checks (the step-size rule compiles a small program per law)
    # are queued ahead of the runs, so they run side by side and every run starts once all
    # have passed; before_run() comes then, and nothing is written before.
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=max(1, min(len(order), len(devices) + 1)))
    checks = [pool.submit(batches[0].check) for batches in order]
    futures = [({c.key for b in batches for c, _ in b.members}, pool.submit(run, i, batches)) for i, batches in enumerate(order)]
    try:
        for check in checks:
            check.result()
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    if before_run:
        before_run()
    if log:
        log(f"{len(cases)} runs in {sum(map(len, order))} batched calls on {len(devices)} device(s) ...")
    return PendingRuns(cases, futures, pool)


def run_cases(cases: list[Case], opts, *, log: Callable[[str], None] | None = None,
              before_run: Callable[[], None] | None = None) -> dict[Hashable, Any]:
    """Simulate every case (trajectories recorded every ``opts.record_dt``); returns
    {key: SimResult of that case, NumPy leaves, no batch axis}, in the order of ``cases``
    (:func:`start_cases`, then :meth:`PendingRuns.all`)."""
    return start_cases(cases, opts, log=log, before_run=before_run).all()


def error_coordinates(result):
    """A sampled NDO-SMC result with its observer state [z2hat, d1hat, z4hat, d2hat] in the
    continuous runs' error coordinates [e2, d1hat, e4, d2hat] (what the figures read)."""
    tr = result.trajectory
    z = np.asarray(tr.z)
    xc = np.asarray(tr.xc) - np.stack([z[..., 1], 0 * z[..., 0], z[..., 3], 0 * z[..., 0]], -1)
    return result._replace(trajectory=tr._replace(xc=xc))


def resampled(result, record_dt: float):
    """``result`` with its trajectory thinned to about one sample per ``record_dt`` (s)."""
    tr = result.trajectory
    axis = np.ndim(tr.t) - 1  # the time axis of every leaf (after the batch axes)
    t = np.asarray(tr.t).reshape(-1, np.shape(tr.t)[-1])[0]
    k = max(1, int(round(record_dt / (t[1] - t[0])))) if t.size > 1 else 1
    index = (slice(None),) * axis + (slice(None, None, k),)
    return result._replace(trajectory=jax.tree_util.tree_map(lambda a: np.asarray(a)[index], tr))


def stack_results(results: dict, keys) -> Any:
    """One SimResult with a leading axis over ``keys`` (e.g. IC-(1), IC-(2) of a controller)."""
    return jax.tree_util.tree_map(lambda *a: np.stack(a), *(results[k] for k in keys))


def rows(results, kind: str, names, with_paper: bool = True) -> list[dict[str, Any]]:
    """Table rows (controller, ic, records, the paper's row) of the cases (kind, name, ic) in ``results``."""
    out = []
    for name in names:
        for ic in IC_NAMES:
            if (kind, name, ic) in results:
                rec = result_records(results[(kind, name, ic)])[0]
                out.append({"controller": name, "ic": ic, **rec, "paper": paper.TABLE1.get((name, ic)) if with_paper else None})
    return out


def by_controller(results, kind: str, names) -> dict[str, Any]:
    """{name: SimResult over IC-(1), IC-(2)} of the cases (kind, name, ic) in ``results``."""
    return {n: stack_results(results, [(kind, n, ic) for ic in IC_NAMES]) for n in names if (kind, n, IC_NAMES[0]) in results}


def sensitivity_rows(results) -> list[dict[str, Any]]:
    """Rows of the interpretation sensitivity (cases ("sens", assignment, compensation, Omega, ic))."""
    return [{"assignment": k[1], "compensation": k[2], "Omega": float(k[3]), "ic": k[4], **result_records(r)[0]}
            for k, r in results.items() if k[0] == "sens"]


def j2_rows(results) -> list[dict[str, Any]]:
    """Rows of the J2-closure sensitivity (cases ("j2", ratio, ic))."""
    return [{"J2_ratio": float(k[1]), "J2": float(FurutaParams.paper(J2_ratio=k[1]).J2), "ic": k[2], **result_records(r)[0]}
            for k, r in results.items() if k[0] == "j2"]

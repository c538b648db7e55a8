"""Reproduction of the paper's Section 6: Table 1, Figs. 3-6 and a claims report.

``furuta-jax reproduce --out DIR`` calls :func:`reproduce`. Every number in the report
is computed here from the simulations; nothing is copied from the paper except the
paper's own Table 1 (``furuta_jax.model.paper``) shown side by side. The runs are batched into a
few compiled calls (:mod:`furuta_jax.reproduce.runs`), the figures are drawn by
:mod:`furuta_jax.reproduce.figures` and the text is formatted by :mod:`furuta_jax.reproduce.report`.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from furuta_jax._internal.folders import hold
from furuta_jax.reproduce import figures as _figs
from furuta_jax.reproduce import report as text
from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
from furuta_jax.output.io import write_csv, write_json, write_text
from furuta_jax.model.linear import sliding_surface
from furuta_jax.controllers.observer import ASSIGNMENTS
from furuta_jax.model.params import PAPER_VARIATION, FurutaParams
from furuta_jax.rig.presets import design_options, make_controller
from furuta_jax.controllers.registry import BUILTIN_CONTROLLERS, controller_label
from furuta_jax.reproduce.runs import (AS_PRINTED_DT, BUDGET, BUDGET_TOLERANCE, COUPLED_DT, IC_NAMES, SAMPLED_DT, TOLERANCE,
                                      Case, initial_states, resampled, run_cases, solver_plan, start_cases)
from furuta_jax.reproduce.runs import by_controller as _by_controller, j2_rows as _j2_rows, rows as _rows
from furuta_jax.reproduce.runs import sensitivity_rows as _sensitivity_rows, stack_results
from furuta_jax.rig import RigSettings
from furuta_jax.sim.simulation import SimConfig

__all__ = ["ReproduceOptions", "reproduce", "table1", "sensitivity", "cases", "CONTROLLER_LABELS", "J2_RATIOS"]

CONTROLLER_LABELS = {name: controller_label(name) for name in BUILTIN_CONTROLLERS}
SENSITIVITY_OMEGAS = (0.01, 0.05, 0.2)
J2_RATIOS = (0.02, 0.05, 0.1, 0.15, 0.2, 1.0 / 3.0, 0.5, 1.0)
"""Closures J2 / (m2 l2^2) of the J2 sensitivity table (1/3: the default uniform rod)."""


@dataclasses.dataclass(frozen=True)
class ReproduceOptions:
    """Settings of a reproduction run.

    Attributes:
        t_final: horizon (s).
        solver, dt: one integrator (``"rk4"`` or ``"lawson_rk4"``) and step (s) for every run;
            ``None`` (default): the fast plan of :mod:`furuta_jax.reproduce.runs` (Lawson RK4 at
            1e-3 s where it is accurate, RK4 where it is not), within
            :data:`~furuta_jax.reproduce.runs.TOLERANCE` of the reference.
        reference: the RK4 reference at ``dt`` (default 5e-5 s) for every run.
        Omega: NDO-SMC boundary layer.
        assignment, compensation: NDO-SMC interpretation choices (see README).
        K: ``"printed"`` (the paper's K, default) or ``"lqr"`` (K_LQR of the paper's Q, R)
            as the NDO-SMC sliding surface.
        variations: apply the paper's parameter variations to the plant.
        disturbance: apply the paper's external disturbances.
        record_dt: sampling interval of the plotted trajectories (s).
        sensitivity: also compute the interpretation-choice and J2-closure sensitivity tables.
        budget: also compute Table 1 and Figs. 3-6 at the stated budget
            (:data:`~furuta_jax.reproduce.runs.BUDGET`).
        extra_controllers: further registered controller names (``furuta_jax.controllers.registry``)
            simulated on the same cases and added to Table 1 (built with their defaults).
        rig: the rig in the loop (:class:`furuta_jax.rig.RigSettings`: actuator, friction,
            sampling, preset; default: all off). A preset replaces the paper's plant and
            redesigns the controllers (:mod:`furuta_jax.rig.presets`).
    """

    t_final: float = 20.0
    dt: float | None = None
    solver: str | None = None
    reference: bool = False
    Omega: float = DEFAULT_OMEGA
    assignment: str = "as_printed"
    compensation: str = "consistent"
    K: str = "printed"
    variations: bool = True
    disturbance: bool = True
    record_dt: float = 0.01
    sensitivity: bool = True
    budget: bool = True
    extra_controllers: tuple[str, ...] = ()
    rig: RigSettings = RigSettings()

    def config(self, record: bool = False, name: str = "ndo_smc") -> SimConfig:
        """The simulation settings of ``name``'s Table 1 runs (``record``: save the trajectories every ``record_dt``)."""
        solver, dt = solver_plan(name, self.compensation, self.solver, self.dt, self.reference)
        if self.rig.ts is not None and not self.reference and self.dt is None:
            dt = self.rig.ts / np.ceil(self.rig.ts / SAMPLED_DT - 1e-9)
        save_every = max(1, int(round(self.record_dt / dt))) if record else None
        self.rig.validate(dt=dt, t_final=self.t_final)
        return SimConfig(t_final=self.t_final, dt=dt, solver=solver, save_every=save_every,
                         **self.rig.sim_kwargs()).validate()

    def nominal(self) -> FurutaParams:
        """The nominal plant: the paper's (32), or the preset's."""
        return self.rig.plant(FurutaParams.paper())

    def plant(self, J2_ratio: float | None = None) -> FurutaParams:
        """The simulated plant: the nominal one (or the paper's with closure ``J2_ratio``), with
        the paper's variations unless ``variations=False``."""
        nominal = self.nominal() if J2_ratio is None else FurutaParams.paper(J2_ratio=J2_ratio)
        return nominal.scaled(PAPER_VARIATION) if self.variations else nominal

    def sliding_surface(self, K: str | None = None) -> np.ndarray:
        """The NDO-SMC's K (4,): ``K`` (default: this run's) by name, or the preset's K_LQR."""
        if self.rig.preset is not None:
            return np.asarray(design_options("ndo_smc", self.rig.preset)["K"])
        return sliding_surface(K or self.K)

    def ndo_smc(self, **changes):
        """This run's NDO-SMC, with ``changes`` (K, Omega, assignment, compensation) applied."""
        opts = dict(K=self.sliding_surface(), Omega=self.Omega, assignment=self.assignment, compensation=self.compensation)
        return make_controller("ndo_smc", self.rig.preset, **{**opts, **changes})

    def controllers(self) -> dict[str, Any]:
        names = BUILTIN_CONTROLLERS + tuple(n for n in self.extra_controllers if n not in BUILTIN_CONTROLLERS)
        return {name: self.ndo_smc() if name == "ndo_smc" else make_controller(name, self.rig.preset) for name in names}

    def plan_text(self) -> str:
        """The solvers of the run, for the report."""
        if self.reference or self.solver is not None or self.dt is not None:
            solver, dt = solver_plan("ndo_smc", None, self.solver, self.dt, self.reference)
            return f"{solver} step {dt:g} s for every run"
        return (f"fast plan: Lawson RK4 at 1e-3 s (NDO-SMC with the consistent or unweighted compensation, LQR), RK4 "
                f"at {COUPLED_DT:g} s (coupled SMC) and at {AS_PRINTED_DT:g} s (as_printed compensation); Table 1 indices within "
                + ", ".join(f"{controller_label(k)} {v:g}" for k, v in TOLERANCE.items())
                + " (relative) of the RK4 reference (`--reference`)")


def cases(opts: ReproduceOptions, *, table: bool = True) -> list[Case]:
    """Every run of the report (``table=False``: Table 1 alone is left out too only if nothing
    else asks for it; see :func:`table1` and :func:`sensitivity`)."""
    plant, dist = opts.plant(), float(opts.disturbance)
    controllers = opts.controllers()
    out = []
    for name, controller in controllers.items():
        for ic, z0 in zip(IC_NAMES, initial_states()):
            if table:  # the phase portraits (fig6) want (nearly) every step of the two SMCs
                every = _figs.phase_stride(opts.config(name=name).n_steps) if name in ("ndo_smc", "coupled_smc") else None
                out.append(Case(("table", name, ic), name, controller, z0, plant, dist, record_every=every))
                out.append(Case(("nodist", name, ic), name, controller, z0, plant, 0.0, record=False))
                if opts.rig.preset is None:  # both sliding surfaces, for the offset section
                    if name == "ndo_smc":
                        for K in ("printed", "lqr"):
                            out.append(Case(("surface", K, ic), name, opts.ndo_smc(K=sliding_surface(K)), z0, plant, dist))
            if opts.budget and name in BUILTIN_CONTROLLERS:
                out.append(Case(("budget", name, ic), name, controller, z0, plant, dist, budget=True))
    if opts.sensitivity:
        out += _sensitivity_cases(opts)
    return out


def _sensitivity_cases(opts: ReproduceOptions) -> list[Case]:
    plant, dist = opts.plant(), float(opts.disturbance)
    out = []
    for a in ASSIGNMENTS:
        for c in COMPENSATIONS:
            for omega in SENSITIVITY_OMEGAS:
                ctrl = opts.ndo_smc(assignment=a, compensation=c, Omega=omega)
                out += [Case(("sens", a, c, omega, ic), "ndo_smc", ctrl, z0, plant, dist, record=False)
                        for ic, z0 in zip(IC_NAMES, initial_states())]
    if opts.rig.preset is None:
        for ratio in J2_RATIOS:
            out += [Case(("j2", ratio, ic), "ndo_smc", opts.ndo_smc(), z0, opts.plant(ratio), dist, record=False)
                    for ic, z0 in zip(IC_NAMES, initial_states())]
    return out


def table1(opts: ReproduceOptions):
    """Simulate every controller on IC-(1), IC-(2); returns (rows, results by controller), the
    trajectories recorded every ``opts.record_dt``."""
    picked = [c for c in cases(dataclasses.replace(opts, sensitivity=False, budget=False)) if c.key[0] == "table"]
    results = run_cases(picked, opts)
    names = list(opts.controllers())
    by_name = {k: resampled(v, opts.record_dt) for k, v in _by_controller(results, "table", names).items()}
    return _rows(results, "table", names), by_name


def sensitivity(opts: ReproduceOptions) -> list[dict[str, Any]]:
    """NDO-SMC Table 1 for every assignment x compensation x Omega in SENSITIVITY_OMEGAS."""
    picked = [c for c in _sensitivity_cases(opts) if c.key[0] == "sens"]
    return _sensitivity_rows(run_cases(picked, opts))


def _write_table(out: Path, stem: str, config: dict, rows) -> None:
    keys = ("controller", "ic", "status", "t_event", "phi1", "phi2", "max_abs_u", "paper")
    write_json(out / f"{stem}.json", {"config": config, "rows": [{k: r[k] for k in keys} for r in rows]})
    write_csv(out / f"{stem}.csv", *text.csv_rows(rows))
    write_text(out / f"{stem}.md", text.table_markdown(rows))


def reproduce(out_dir, opts: ReproduceOptions = ReproduceOptions(), *, log: Callable[[str], None] = print,
              figure=None) -> dict[str, Any]:
    """Write table1.{json,csv,md}, table1_budget.*, fig3-6 (and *_budget), sensitivity.json and report.md
    into ``out_dir``; returns the table. ``figure``: the figures' format and dpi
    (:class:`furuta_jax.output.figure.FigureOptions`; default PNG)."""
    out = Path(out_dir)
    start = time.perf_counter()

    held = []  # the folder's lock, kept while this function writes into it

    def before_run():  # every input checked: nothing is written or logged before
        held.append(hold(out))  # creates the folder, refuses a second run into it, removes stale temporary files
        log(f"simulating Table 1, the sensitivity and budget runs ({opts.t_final:g} s horizon, "
            f"{opts.plan_text().split(';')[0]}) ...")

    planned = cases(opts)
    pending = start_cases(planned, opts, log=log, before_run=before_run, first=lambda c: c.key[0] == "table")
    # Table 1 and its figures as soon as their runs are done, while the other batches still compile and run.
    results = pending.get(c.key for c in planned if c.key[0] == "table")
    names = list(opts.controllers())
    rows, phase = _rows(results, "table", names), _by_controller(results, "table", ("ndo_smc", "coupled_smc"))
    by_name = {n: resampled(r, opts.record_dt) for n, r in _by_controller(results, "table", names).items()}
    config = {**{k: v for k, v in dataclasses.asdict(opts).items() if k != "rig"}, **opts.rig.to_json(),
              "plant": opts.plant().as_dict(), "nominal": opts.nominal().as_dict(),
              "K_ndo_smc": [float(k) for k in opts.sliding_surface()]}
    table = {"config": config, "rows": [{k: r[k] for k in ("controller", "ic", "status", "t_event", "phi1", "phi2", "max_abs_u", "paper")} for r in rows]}
    _write_table(out, "table1", config, rows)
    log("drawing figures ...")
    _figs.figures(out, opts, by_name, rows, figure, phase=phase)
    results = pending.all()
    budget_rows = _rows(results, "budget", names, with_paper=False)
    if budget_rows:
        _write_table(out, "table1_budget", {**config, "budget": BUDGET.to_json()}, budget_rows)
        _figs.budget_figures(out, opts, _by_controller(results, "budget", BUILTIN_CONTROLLERS), budget_rows, figure)
    nodist = _rows(results, "nodist", names, with_paper=False)
    report = ["# Reproduction report", "",
              f"Horizon {opts.t_final:g} s, {opts.plan_text()}, Omega = {opts.Omega:g}, observer gains "
              f"{opts.assignment}, compensation {opts.compensation}, plant {'with the paper variations' if opts.variations else 'nominal'}, "
              f"disturbances {'on' if opts.disturbance else 'off'}{opts.rig.describe()}.", "", "## Claims", "",
              text.md_table(["claim", "holds", "evidence"], [[c, "yes" if ok else "NO", ev] for c, ok, ev in text.claims(rows, by_name)])]
    report += ["", "## Table 1", "", text.table_markdown(rows)]
    if nodist:
        report.append(text.nodist_section(rows, nodist))
    if ("surface", "printed", "IC1") in results:
        surfaces = {"printed K": sliding_surface("printed"), "K_LQR": sliding_surface("lqr")}
        late = {label: text.late_max_phi1(stack_results(results, [("surface", k, ic) for ic in IC_NAMES]))
                for label, k in (("printed K", "printed"), ("K_LQR", "lqr"))}
        ndo_ic1 = next(r for r in rows if r["controller"] == "ndo_smc" and r["ic"] == "IC1")
        report.append(text.offset_section(opts.plant(), opts.config().disturbance, opts.t_final, surfaces, ndo_ic1, late))
    if budget_rows:
        fast = not (opts.reference or opts.solver or opts.dt)
        note = (f"The plant is integrated by RK4 at {SAMPLED_DT:g} s between samples; the indices are within "
                + ", ".join(f"{controller_label(k)} {v:g}" for k, v in BUDGET_TOLERANCE.items())
                + " of `--reference` (encoder rounding and sgn() switching amplify step differences)") if fast else ""
        report.append(text.budget_section(rows, budget_rows, BUDGET, note + "." if note else ""))
    report.append(text.design_section(opts.K, opts.assignment))
    sens = _sensitivity_rows(results)
    if sens:
        report.append(text.sensitivity_markdown(sens))
    j2 = _j2_rows(results)
    if j2:
        report.append(text.j2_markdown(j2))
    if sens or j2:
        write_json(out / "sensitivity.json", {"interpretation": sens, "J2": j2})
    report.append(f"Wall time {time.perf_counter() - start:.1f} s.\n")
    write_text(out / "report.md", "\n".join(report))
    log(f"wrote {out}/ (table1*, fig3-6*, report.md) in {time.perf_counter() - start:.1f} s")
    for lock in held:
        lock.release()
    return table

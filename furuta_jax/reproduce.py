"""Reproduction of the paper's Section 6: Table 1, Figs. 3-6 and a claims report.

``furuta-jax reproduce --out DIR`` calls :func:`reproduce`. Every number in the report
is computed here from the simulations; nothing is copied from the paper except the
paper's own Table 1 (``furuta_jax.paper``) shown side by side. The runs are batched into a
few compiled calls (:mod:`furuta_jax.reproduce_runs`), the text is formatted by
:mod:`furuta_jax.reproduce_report`.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax import paper
from furuta_jax import reproduce_report as text
from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
from furuta_jax.dynamics import dynamics
from furuta_jax.io import write_csv, write_json, write_text
from furuta_jax.linear import sliding_surface
from furuta_jax.observer import ASSIGNMENTS, lumped_disturbance, observer_estimates
from furuta_jax.params import PAPER_VARIATION, FurutaParams
from furuta_jax.presets import design_options, make_controller
from furuta_jax.registry import BUILTIN_CONTROLLERS, controller_label
from furuta_jax.reproduce_runs import (AS_PRINTED_DT, BUDGET, BUDGET_TOLERANCE, COUPLED_DT, IC_NAMES, SAMPLED_DT, TOLERANCE,
                                      Case, error_coordinates, resampled, run_cases, solver_plan, start_cases)
from furuta_jax.reproduce_runs import by_controller as _by_controller, j2_rows as _j2_rows, rows as _rows
from furuta_jax.reproduce_runs import _to_numpy, sensitivity_rows as _sensitivity_rows, stack_results
from furuta_jax.rig import RigSettings
from furuta_jax.simulation import SimConfig, simulate_batch

__all__ = ["ReproduceOptions", "reproduce", "table1", "sensitivity", "cases", "CONTROLLER_LABELS", "J2_RATIOS"]

CONTROLLER_LABELS = {name: controller_label(name) for name in BUILTIN_CONTROLLERS}
SENSITIVITY_OMEGAS = (0.01, 0.05, 0.2)
J2_RATIOS = (0.02, 0.05, 0.1, 0.15, 0.2, 1.0 / 3.0, 0.5, 1.0)
"""Closures J2 / (m2 l2^2) of the J2 sensitivity table (1/3: the default uniform rod)."""
_claims = text.claims  # the claims graded from the rows (tests grade synthetic rows)


@dataclasses.dataclass(frozen=True)
class ReproduceOptions:
    """Settings of a reproduction run.

    Attributes:
        t_final: horizon (s).
        solver, dt: one integrator (``"rk4"`` or ``"lawson_rk4"``) and step (s) for every run;
            ``None`` (default): the fast plan of :mod:`furuta_jax.reproduce_runs` (Lawson RK4 at
            1e-3 s where it is accurate, RK4 where it is not), within
            :data:`~furuta_jax.reproduce_runs.TOLERANCE` of the reference.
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
            (:data:`~furuta_jax.reproduce_runs.BUDGET`).
        extra_controllers: further registered controller names (``furuta_jax.registry``)
            simulated on the same cases and added to Table 1 (built with their defaults).
        rig: the rig in the loop (:class:`furuta_jax.rig.RigSettings`: actuator, friction,
            sampling, preset; default: all off). A preset replaces the paper's plant and
            redesigns the controllers (:mod:`furuta_jax.presets`).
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


def _ics() -> np.ndarray:
    return np.stack([paper.INITIAL_CONDITIONS[k] for k in IC_NAMES])


def cases(opts: ReproduceOptions, *, table: bool = True) -> list[Case]:
    """Every run of the report (``table=False``: Table 1 alone is left out too only if nothing
    else asks for it; see :func:`table1` and :func:`sensitivity`)."""
    plant, dist = opts.plant(), float(opts.disturbance)
    controllers = opts.controllers()
    out = []
    for name, controller in controllers.items():
        for ic, z0 in zip(IC_NAMES, _ics()):
            if table:  # the phase portraits (fig6) want (nearly) every step of the two SMCs
                every = _phase_stride(opts.config(name=name).n_steps) if name in ("ndo_smc", "coupled_smc") else None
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
                        for ic, z0 in zip(IC_NAMES, _ics())]
    if opts.rig.preset is None:
        for ratio in J2_RATIOS:
            out += [Case(("j2", ratio, ic), "ndo_smc", opts.ndo_smc(), z0, opts.plant(ratio), dist, record=False)
                    for ic, z0 in zip(IC_NAMES, _ics())]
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


@jax.jit
def _lumped_along(plant, disturbance, scale, A, B, t, z, u):
    def one(t, z, u):
        d = scale * disturbance(t)
        zdot = dynamics(plant, z, u) + jnp.stack([0.0 * d[0], d[0], 0.0 * d[0], d[1]])
        return lumped_disturbance(zdot, z, u, A, B)

    return jax.vmap(one)(t, z, u)


def _lumped(opts: ReproduceOptions, traj, controller) -> np.ndarray:
    """True lumped disturbances [d1, d2] along a recorded trajectory, (n, 2)."""
    n = np.shape(traj.t)[0]
    padded = 1 << max(0, n - 1).bit_length()  # a few lengths, a few compiled programs
    t, z, u = (np.concatenate([a, np.repeat(a[-1:], padded - n, 0)]) for a in (traj.t, traj.z, traj.u))
    return np.asarray(_lumped_along(opts.plant(), opts.config().disturbance, 1.0 if opts.disturbance else 0.0,
                                    controller.A, controller.B, t, z, u))[:n]


PHASE_SAMPLES = 200_000
"""Most samples per trajectory of the phase portraits (fig6): every step up to this, else every k-th."""


def _phase_stride(n_steps: int) -> int:
    """Steps between the phase portraits' samples: 1, or the least that keeps them within PHASE_SAMPLES."""
    return max(1, -(-n_steps // PHASE_SAMPLES))


def _phase_results(opts: ReproduceOptions, names) -> dict[str, Any]:
    """``names`` on IC-(1), IC-(2) recorded at (nearly) every step of their own solver, for the phase portraits."""
    controllers, out = opts.controllers(), {}
    for name in names:
        dt = opts.config(name=name).dt
        stride = _phase_stride(opts.config(name=name).n_steps)
        config = dataclasses.replace(opts, record_dt=stride * dt).config(record=True, name=name)
        out[name] = simulate_batch(controllers[name], opts.plant(), _ics(), config,
                                   disturbance=np.full(2, float(opts.disturbance)))
    return out


def _figures(out: Path, opts: ReproduceOptions, results, rows, figure=None, phase=None) -> list[str]:
    """fig3-6 in ``figure.format`` (:class:`furuta_jax._figure.FigureOptions`); returns the file names.
    ``phase``: the results the phase portraits (fig6) are drawn from (default: NDO-SMC and coupled SMC
    rerun and recorded at (nearly) every step)."""
    from furuta_jax._figure import FigureOptions, label, save_figure, subplots, symbol

    figure = figure or FigureOptions()
    status = {(r["controller"], r["ic"]): r for r in rows}
    written = []

    def save(fig, stem):
        path = save_figure(fig, figure.path(out, stem), dpi=figure.dpi)
        written.append(path.name)

    def traj(name, i, source=results):
        tr = _to_numpy(source[name].trajectory)
        tr = jax.tree_util.tree_map(lambda a: a[i], tr)
        t_event = status[(name, IC_NAMES[i])]["t_event"]
        keep = tr.t <= (t_event if t_event is not None else np.inf)
        return jax.tree_util.tree_map(lambda a: a[keep], tr), t_event

    styles = {"ndo_smc": dict(color="C0", lw=1.4), "coupled_smc": dict(color="C3", lw=0.9, alpha=0.85)}
    for i, (stem, ic) in enumerate((("fig3_ic1", "IC1"), ("fig4_ic2", "IC2"))):
        fig, axes = subplots(4, 1, figsize=(8, 9), sharex=True)
        for name, style in styles.items():
            tr, t_event = traj(name, i)
            legend = f"{controller_label(name)} ({status[(name, ic)]['status']})"
            for ax, y in zip(axes, (tr.z[:, 0], tr.z[:, 2], tr.u, tr.sigma)):
                ax.plot(tr.t, y, label=legend, **style)
            if t_event is not None:
                for ax in axes:
                    ax.axvline(t_event, color=style["color"], ls=":", lw=1)
        for ax, name in zip(axes, ("phi1", "phi2", "u", "sigma")):
            ax.set_ylabel(label(name))
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel(label("t"))
        axes[0].legend(loc="upper right", fontsize=8)
        z0 = paper.INITIAL_CONDITIONS[ic]
        fig.suptitle(f"{ic}: $z(0)$ = [{z0[0]:.3g}, {z0[1]:.3g}, {z0[2]:.3g}, {z0[3]:.3g}], "
                     f"{'varied' if opts.variations else 'nominal'} plant, disturbance {'on' if opts.disturbance else 'off'}")
        fig.tight_layout()
        save(fig, stem)

    ctrl = opts.controllers()["ndo_smc"]
    fig, axes = subplots(2, 4, figsize=(14, 6), sharex=True)
    for i, ic in enumerate(IC_NAMES):
        tr, _ = traj("ndo_smc", i)
        d = _lumped(opts, tr, ctrl)
        est = observer_estimates(tr.xc, tr.z)
        panels = [(tr.z[:, 1], est[:, 0], "phi1dot"), (tr.z[:, 3], est[:, 2], "phi2dot"),
                  (d[:, 0], tr.xc[:, 1], "d1"), (d[:, 1], tr.xc[:, 3], "d2")]
        for ax, (true, estimate, name) in zip(axes[i], panels):
            sym = symbol(name)[1:-1]
            ax.plot(tr.t, true, color="k", lw=1.2, label=symbol(name))
            ax.plot(tr.t, estimate, color="C1", lw=1.0, ls="--", label=f"estimate $\\hat{{{sym}}}$")
            ax.set_title(f"{ic}: {label(name)}", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel(label("t"))
    fig.suptitle(f"NDO-SMC: states and observer estimates (gain assignment {opts.assignment})")
    fig.tight_layout()
    save(fig, "fig5_estimates")

    fine = phase if phase is not None else _phase_results(opts, tuple(styles))
    fig, axes = subplots(2, 2, figsize=(10, 8))
    for i, ic in enumerate(IC_NAMES):
        for name, style in styles.items():
            tr, _ = traj(name, i, fine)
            for j, (a, b, xl, yl) in enumerate(((0, 1, "phi1", "phi1dot"), (2, 3, "phi2", "phi2dot"))):
                ax = axes[i, j]
                ax.plot(tr.z[:, a], tr.z[:, b], label=controller_label(name), **style)
                ax.plot(tr.z[0, a], tr.z[0, b], "o", color=style["color"])
                ax.set_xlabel(label(xl))
                ax.set_ylabel(label(yl))
                ax.set_title(f"{ic}: {'arm' if j == 0 else 'pendulum'} phase portrait", fontsize=10)
                ax.grid(alpha=0.3)
        axes[i, 0].legend(fontsize=8)
    every = float(fine["ndo_smc"].trajectory.t[0, 1] - fine["ndo_smc"].trajectory.t[0, 0])
    fig.suptitle(f"phase portraits, NDO-SMC sampled every {every:.3g} s", fontsize=10)
    fig.tight_layout()
    save(fig, "fig6_phase")
    return written


def _budget_figures(out: Path, opts: ReproduceOptions, results, rows, figure=None, suffix: str = "_budget") -> list[str]:
    """Figs. 3-6 of the budget runs, as ``fig3_ic1{suffix}.png`` and so on (the phase portraits from the
    budget runs' own recorded samples)."""
    results = {**results, "ndo_smc": error_coordinates(results["ndo_smc"])}
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        names = _figures(Path(tmp), opts, results, rows, figure, phase=results)
        moved = []
        for name in names:
            target = f"{Path(name).stem}{suffix}{Path(name).suffix}"
            shutil.move(str(Path(tmp) / name), str(out / target))
            moved.append(target)
    return moved


def _write_table(out: Path, stem: str, config: dict, rows) -> None:
    keys = ("controller", "ic", "status", "t_event", "phi1", "phi2", "max_abs_u", "paper")
    write_json(out / f"{stem}.json", {"config": config, "rows": [{k: r[k] for k in keys} for r in rows]})
    write_csv(out / f"{stem}.csv", *text.csv_rows(rows))
    write_text(out / f"{stem}.md", text.table_markdown(rows))


def reproduce(out_dir, opts: ReproduceOptions = ReproduceOptions(), *, log: Callable[[str], None] = print,
              figure=None) -> dict[str, Any]:
    """Write table1.{json,csv,md}, table1_budget.*, fig3-6 (and *_budget), sensitivity.json and report.md
    into ``out_dir``; returns the table. ``figure``: the figures' format and dpi
    (:class:`furuta_jax._figure.FigureOptions`; default PNG)."""
    out = Path(out_dir)
    start = time.perf_counter()

    def before_run():  # every input checked: nothing is written or logged before
        out.mkdir(parents=True, exist_ok=True)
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
    _figures(out, opts, by_name, rows, figure, phase=phase)
    results = pending.all()
    budget_rows = _rows(results, "budget", names, with_paper=False)
    if budget_rows:
        _write_table(out, "table1_budget", {**config, "budget": BUDGET.to_json()}, budget_rows)
        _budget_figures(out, opts, _by_controller(results, "budget", BUILTIN_CONTROLLERS), budget_rows, figure)
    nodist = _rows(results, "nodist", names, with_paper=False)
    report = ["# Reproduction report", "",
              f"Horizon {opts.t_final:g} s, {opts.plan_text()}, Omega = {opts.Omega:g}, observer gains "
              f"{opts.assignment}, compensation {opts.compensation}, plant {'with the paper variations' if opts.variations else 'nominal'}, "
              f"disturbances {'on' if opts.disturbance else 'off'}{opts.rig.describe()}.", "", "## Claims", "",
              text.md_table(["claim", "holds", "evidence"], [[c, "yes" if ok else "NO", ev] for c, ok, ev in _claims(rows, by_name)])]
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
    return table

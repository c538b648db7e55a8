"""Reproduction of the paper's Section 6: Table 1, Figs. 3-6 and a claims report.

``furuta-jax reproduce --out DIR`` calls :func:`reproduce`. Every number in the report
is computed here from the simulations; nothing is copied from the paper except the
paper's own Table 1 (``furuta_jax.paper``) shown side by side.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax import paper
from furuta_jax.controllers import DEFAULT_OMEGA
from furuta_jax.dynamics import dynamics
from furuta_jax.io import write_csv, write_json, write_text
from furuta_jax.linear import linearize, paper_lqr_gain, sliding_poles, sliding_surface
from furuta_jax.markdown import table as md_table
from furuta_jax.metrics import INDEX_NAMES, result_records
from furuta_jax.observer import ASSIGNMENTS, lumped_disturbance, observer_estimates, observer_poles
from furuta_jax.params import PAPER_VARIATION, FurutaParams
from furuta_jax.presets import design_options, make_controller
from furuta_jax.registry import BUILTIN_CONTROLLERS, controller_label
from furuta_jax.rig import RigSettings
from furuta_jax.simulation import DEFAULT_DT, SimConfig, batch_axes, simulate_batch

__all__ = ["ReproduceOptions", "reproduce", "table1", "sensitivity", "CONTROLLER_LABELS"]

CONTROLLER_LABELS = {name: controller_label(name) for name in BUILTIN_CONTROLLERS}
IC_NAMES = ("IC1", "IC2")
SENSITIVITY_OMEGAS = (0.01, 0.05, 0.2)


@dataclasses.dataclass(frozen=True)
class ReproduceOptions:
    """Settings of a reproduction run.

    Attributes:
        t_final: horizon (s). dt: step (s). solver: ``"rk4"`` (the reference, default) or
            ``"lawson_rk4"`` (fast; not accurate for the ``as_printed`` compensation rows).
        Omega: NDO-SMC boundary layer.
        assignment, compensation: NDO-SMC interpretation choices (see README).
        K: ``"printed"`` (the paper's K, default) or ``"lqr"`` (K_LQR of the paper's Q, R)
            as the NDO-SMC sliding surface.
        variations: apply the paper's parameter variations to the plant.
        disturbance: apply the paper's external disturbances.
        record_dt: sampling interval of the plotted trajectories (s).
        sensitivity: also compute the interpretation-choice sensitivity table.
        extra_controllers: further registered controller names (``furuta_jax.registry``)
            simulated on the same cases and added to Table 1 (built with their defaults).
        rig: the rig in the loop (:class:`furuta_jax.rig.RigSettings`: actuator, friction,
            sampling, preset; default: all off). A preset replaces the paper's plant and
            redesigns the controllers (:mod:`furuta_jax.presets`).
    """

    t_final: float = 20.0
    dt: float = DEFAULT_DT
    solver: str = "rk4"
    Omega: float = DEFAULT_OMEGA
    assignment: str = "as_printed"
    compensation: str = "consistent"
    K: str = "printed"
    variations: bool = True
    disturbance: bool = True
    record_dt: float = 0.01
    sensitivity: bool = True
    extra_controllers: tuple[str, ...] = ()
    rig: RigSettings = RigSettings()

    def config(self, record: bool = False) -> SimConfig:
        """The simulation settings (``record``: save the trajectories every ``record_dt``)."""
        save_every = max(1, int(round(self.record_dt / self.dt))) if record else None
        self.rig.validate(dt=self.dt, t_final=self.t_final)
        return SimConfig(t_final=self.t_final, dt=self.dt, solver=self.solver, save_every=save_every,
                         **self.rig.sim_kwargs()).validate()

    def nominal(self) -> FurutaParams:
        """The nominal plant: the paper's (32), or the preset's."""
        return self.rig.plant(FurutaParams.paper())

    def plant(self) -> FurutaParams:
        """The simulated plant: the nominal one, with the paper's variations unless ``variations=False``."""
        nominal = self.nominal()
        return nominal.scaled(PAPER_VARIATION) if self.variations else nominal

    def sliding_surface(self) -> np.ndarray:
        """The NDO-SMC's K (4,): ``K`` by name, or the preset's K_LQR (:mod:`furuta_jax.presets`)."""
        if self.rig.preset is not None:
            return np.asarray(design_options("ndo_smc", self.rig.preset)["K"])
        return sliding_surface(self.K)

    def controllers(self) -> dict[str, Any]:
        ndo = dict(K=self.sliding_surface(), Omega=self.Omega, assignment=self.assignment, compensation=self.compensation)
        names = BUILTIN_CONTROLLERS + tuple(n for n in self.extra_controllers if n not in BUILTIN_CONTROLLERS)
        return {name: make_controller(name, self.rig.preset, **(ndo if name == "ndo_smc" else {})) for name in names}


def _ics() -> np.ndarray:
    return np.stack([paper.INITIAL_CONDITIONS[k] for k in IC_NAMES])


def table1(opts: ReproduceOptions):
    """Simulate every controller on IC-(1), IC-(2); returns (rows, results by controller)."""
    plant, config = opts.plant(), opts.config(record=True)
    rows, results = [], {}
    for name, controller in opts.controllers().items():
        result = simulate_batch(controller, plant, _ics(), config, disturbance=np.full(2, float(opts.disturbance)))
        results[name] = result
        for ic, rec in zip(IC_NAMES, result_records(result)):
            published = paper.TABLE1.get((name, ic))
            rows.append({"controller": name, "ic": ic, **rec, "paper": published})
    return rows, results


def sensitivity(opts: ReproduceOptions) -> list[dict[str, Any]]:
    """NDO-SMC Table 1 for every assignment x compensation x Omega in SENSITIVITY_OMEGAS."""
    plant, config = opts.plant(), opts.config()
    omegas = np.repeat(np.asarray(SENSITIVITY_OMEGAS), len(IC_NAMES))
    z0 = np.tile(_ics(), (len(SENSITIVITY_OMEGAS), 1))
    out = []
    for assignment in ASSIGNMENTS:
        for compensation in ("consistent", "as_printed"):
            base = make_controller("ndo_smc", opts.rig.preset, K=opts.sliding_surface(), assignment=assignment,
                                   compensation=compensation)
            controller = dataclasses.replace(base, Omega=jnp.asarray(omegas))
            result = simulate_batch(controller, plant, z0, config, disturbance=np.full(len(z0), float(opts.disturbance)),
                                    controller_axes=batch_axes(controller, Omega=0))
            for omega, ic, rec in zip(omegas, np.tile(IC_NAMES, len(SENSITIVITY_OMEGAS)), result_records(result)):
                out.append({"assignment": assignment, "compensation": compensation, "Omega": float(omega), "ic": str(ic), **rec})
    return out


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.4g}"


def _table_markdown(rows) -> str:
    head = ["controller", "IC", "status"] + [f"{a} {n}" for a in ("phi1", "phi2") for n in INDEX_NAMES]
    lines = []
    for r in rows:
        label = controller_label(r["controller"])
        vals = [r[a][n] for a in ("phi1", "phi2") for n in INDEX_NAMES]
        lines.append([f"{label} (ours)", r["ic"], r["status"], *(_fmt(v) for v in vals)])
        if r["paper"]:
            pub = [r["paper"][a][n] for a in ("phi1", "phi2") for n in INDEX_NAMES]
            lines.append([f"{label} (paper)", r["ic"], "", *(_fmt(v) for v in pub)])
            lines.append(["ratio ours/paper", r["ic"], "", *(_fmt(v / p) for v, p in zip(vals, pub))])
    return md_table(head, lines) + "\n"


def _csv_rows(rows):
    header = ["controller", "ic", "status", "t_event_s", "max_abs_u_Nm"]
    header += [f"{a}_{n}{suffix}" for suffix in ("", "_paper", "_ratio") for a in ("phi1", "phi2") for n in INDEX_NAMES]
    body = []
    for r in rows:
        vals = [r[a][n] for a in ("phi1", "phi2") for n in INDEX_NAMES]
        pub = [r["paper"][a][n] for a in ("phi1", "phi2") for n in INDEX_NAMES] if r["paper"] else [None] * len(vals)
        ratio = [v / p if p else None for v, p in zip(vals, pub)]
        body.append([r["controller"], r["ic"], r["status"], r["t_event"], r["max_abs_u"], *vals,
                     *["" if p is None else p for p in pub], *["" if q is None else q for q in ratio]])
    return header, body


def _to_numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def _lumped(opts: ReproduceOptions, traj, controller) -> np.ndarray:
    """True lumped disturbances [d1, d2] along a recorded trajectory, (n, 2)."""
    plant, dist = opts.plant(), opts.config().disturbance
    scale = 1.0 if opts.disturbance else 0.0

    def one(t, z, u):
        d = scale * dist(t)
        zdot = dynamics(plant, z, u) + jnp.stack([0.0 * d[0], d[0], 0.0 * d[0], d[1]])
        return lumped_disturbance(zdot, z, u, controller.A, controller.B)

    return np.asarray(jax.vmap(one)(jnp.asarray(traj.t), jnp.asarray(traj.z), jnp.asarray(traj.u)))


PHASE_SAMPLES = 200_000
"""Most samples per trajectory of the phase portraits (fig6): every step up to this, else every k-th."""


def _phase_stride(n_steps: int) -> int:
    """Steps between the phase portraits' samples: 1, or the least that keeps them within PHASE_SAMPLES."""
    return max(1, -(-n_steps // PHASE_SAMPLES))


def _phase_results(opts: ReproduceOptions, names) -> dict[str, Any]:
    """NDO-SMC and coupled SMC on IC-(1), IC-(2) recorded at (nearly) every step, for the phase portraits."""
    config = dataclasses.replace(opts, record_dt=_phase_stride(opts.config().n_steps) * opts.dt).config(record=True)
    controllers = opts.controllers()
    return {name: simulate_batch(controllers[name], opts.plant(), _ics(), config,
                                 disturbance=np.full(2, float(opts.disturbance))) for name in names}


def _figures(out: Path, opts: ReproduceOptions, results, rows, figure=None) -> list[str]:
    """fig3-6 in ``figure.format`` (:class:`furuta_jax._figure.FigureOptions`); returns the file names."""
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

    fine = _phase_results(opts, tuple(styles))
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
    every = round(float(fine["ndo_smc"].trajectory.t[0, 1] - fine["ndo_smc"].trajectory.t[0, 0]) / opts.dt)
    fig.suptitle(f"phase portraits, sampled every {'step' if every == 1 else f'{every} steps'} "
                 f"(dt = {opts.dt:g} s)", fontsize=10)
    fig.tight_layout()
    save(fig, "fig6_phase")
    return written


def _final_state(result, i: int) -> str:
    z = np.asarray(result.final_z)[i]
    return f"final |phi2| = {abs(z[2]):.3g} rad, max |rate| = {max(abs(z[1]), abs(z[3])):.3g} rad/s"


ARM_REGULATED = 0.1
"""Late max |phi1| (rad) below which the arm counts as regulated in the claims."""


def _late_max_phi1(result) -> np.ndarray | None:
    """max |phi1| (rad) over the second half of each recorded trajectory (None without a trajectory)."""
    if result.trajectory is None:
        return None
    t, z = np.asarray(result.trajectory.t), np.asarray(result.trajectory.z)
    late = t >= t[..., -1:] / 2
    return np.max(np.where(late, np.abs(z[..., 0]), 0.0), axis=-1)


def _claims(rows, results) -> list[tuple[str, bool, str]]:
    by = {(r["controller"], r["ic"]): r for r in rows}
    n1, n2 = by[("ndo_smc", "IC1")], by[("ndo_smc", "IC2")]
    c1, c2 = by[("coupled_smc", "IC1")], by[("coupled_smc", "IC2")]
    claims = []
    ok = n1["status"] == "stabilized" and n2["status"] == "stabilized"
    claims.append(("NDO-SMC stabilizes IC-(1) and IC-(2) under the parameter variations and disturbances", ok,
                   f"IC-(1): {n1['status']} ({_final_state(results['ndo_smc'], 0)}); "
                   f"IC-(2): {n2['status']} ({_final_state(results['ndo_smc'], 1)})"))
    ev = f" at t = {c2['t_event']:.4g} s" if c2["t_event"] is not None else ""
    claims.append(("Coupled SMC fails on IC-(2)", c2["status"] != "stabilized", f"coupled SMC on IC-(2): {c2['status']}{ev}"))
    ratios = {n: c1["phi1"][n] / n1["phi1"][n] for n in INDEX_NAMES}
    printed = {n: paper.TABLE1[("coupled_smc", "IC1")]["phi1"][n] / paper.TABLE1[("ndo_smc", "IC1")]["phi1"][n]
               for n in INDEX_NAMES}
    claims.append(("NDO-SMC's phi1 indices are as much smaller than coupled SMC's on IC-(1) as the paper reports "
                   "(coupled/NDO ratio at least the paper's for every index)",
                   all(ratios[n] >= printed[n] for n in INDEX_NAMES),
                   "coupled/NDO ratio: " + ", ".join(f"{n} {r:.3g}x" for n, r in ratios.items())
                   + " (paper: " + ", ".join(f"{n} {r:.3g}x" for n, r in printed.items()) + ")"))
    late = _late_max_phi1(results["ndo_smc"])
    if late is not None:
        claims.append((f"NDO-SMC regulates the arm under the disturbance (max |phi1| over the second half of the run "
                       f"<= {ARM_REGULATED:g} rad on both ICs)", bool(np.all(late <= ARM_REGULATED)),
                       f"max |phi1| over the second half: IC-(1) {late[0]:.3g} rad, IC-(2) {late[1]:.3g} rad"))
    return claims


def _design_section(opts: ReproduceOptions) -> str:
    nominal = FurutaParams.paper()
    A, B = (np.asarray(m) for m in linearize(nominal))
    K_lqr = paper_lqr_gain()
    lines = ["## Model and design", "",
             f"Nominal parameters (from (32), uniform-rod closure J2 = m2 l2^2/3): " + ", ".join(f"{k} = {v:.6g}" for k, v in nominal.as_dict().items()),
             f"(SI units). Their linearization reproduces (32): max relative difference "
             f"{max(np.max(np.abs(A - paper.A)) / np.max(np.abs(paper.A)), np.max(np.abs(B - paper.B)) / np.max(np.abs(paper.B))):.2e}.", ""]
    body = []
    for name, K in (("printed K", paper.K), ("K_LQR of printed Q, R", K_lqr)):
        poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if abs(p.imag) > 1e-9 else f"{p.real:.4g}" for p in np.asarray(sliding_poles(paper.A, paper.B, K)))
        body.append([name, *(f"{k:.4g}" for k in K), poles])
    lines += [md_table(["sliding surface", "K1", "K2", "K3", "K4", "sliding-mode poles (rad/s)"], body)]
    lines += ["", f"This run uses the {'printed K' if opts.K == 'printed' else 'K_LQR'} for the NDO-SMC and K_LQR for the LQR baseline.", ""]
    body = []
    for assignment in ASSIGNMENTS:
        poles = observer_poles(paper.P_GAINS, assignment)
        fmt = lambda ps: ", ".join(f"{p.real:.4g}{p.imag:+.3g}j" if abs(p.imag) > 1e-9 else f"{p.real:.4g}" for p in ps)  # noqa: E731
        mark = " (this run)" if assignment == opts.assignment else ""
        slowest = 1.0 / float(np.min(np.abs(poles.real)))
        body.append([f"{assignment}{mark}", fmt(poles[:2]), fmt(poles[2:]), f"{slowest:.3g}"])
    lines += [md_table(["observer gain assignment", "arm channel poles (rad/s)", "pendulum channel poles (rad/s)", "slowest time constant (s)"], body)]
    lines += ["", "With the as-printed assignment the disturbance estimates converge over tens of seconds, so in "
              "fig5_estimates.png d1hat and d2hat stay far from the lumped disturbances while the velocity estimates "
              "track (their fast poles); the swapped assignment estimates them to within 5 % in under a second (tested)."]
    return "\n".join(lines) + "\n"


def _sensitivity_markdown(sens) -> str:
    head = ["assignment", "compensation", "Omega", "IC", "status", "phi1 IAE", "phi1 ITSE", "phi2 IAE", "phi2 ITSE", "max abs u (N m)"]
    body = [[s["assignment"], s["compensation"], f"{s['Omega']:g}", s["ic"], s["status"], _fmt(s["phi1"]["IAE"]),
             _fmt(s["phi1"]["ITSE"]), _fmt(s["phi2"]["IAE"]), _fmt(s["phi2"]["ITSE"]), _fmt(s["max_abs_u"])] for s in sens]
    return "\n".join(["## Sensitivity to the interpretation choices (NDO-SMC)", "", md_table(head, body)]) + "\n"


def _rig_text(opts: ReproduceOptions) -> str:
    """The rig settings for the report ('' when all are off, as in the paper)."""
    return opts.rig.describe()


def reproduce(out_dir, opts: ReproduceOptions = ReproduceOptions(), *, log: Callable[[str], None] = print,
              figure=None) -> dict[str, Any]:
    """Write table1.{json,csv,md}, fig3-6 and report.md into ``out_dir``; returns the table.

    ``figure``: the figures' format and dpi (:class:`furuta_jax._figure.FigureOptions`; default PNG)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    log(f"simulating Table 1 ({opts.t_final:g} s horizon, dt = {opts.dt:g} s) ...")
    rows, results = table1(opts)
    config = {**{k: v for k, v in dataclasses.asdict(opts).items() if k != "rig"}, **opts.rig.to_json(),
              "plant": opts.plant().as_dict(), "nominal": opts.nominal().as_dict(), "K_ndo_smc": [float(k) for k in opts.sliding_surface()]}
    table = {"config": config, "rows": [{k: r[k] for k in ("controller", "ic", "status", "t_event", "phi1", "phi2", "max_abs_u", "paper")} for r in rows]}
    write_json(out / "table1.json", table)
    write_csv(out / "table1.csv", *_csv_rows(rows))
    write_text(out / "table1.md", _table_markdown(rows))
    log("drawing figures ...")
    _figures(out, opts, results, rows, figure)
    sens = []
    if opts.sensitivity:
        log("sensitivity table (4 interpretation combinations x 3 Omega x 2 ICs) ...")
        sens = sensitivity(opts)
    claims = _claims(rows, results)
    report = ["# Reproduction report", "",
              f"Horizon {opts.t_final:g} s, {opts.solver} step {opts.dt:g} s, Omega = {opts.Omega:g}, observer gains "
              f"{opts.assignment}, compensation {opts.compensation}, plant {'with the paper variations' if opts.variations else 'nominal'}, "
              f"disturbances {'on' if opts.disturbance else 'off'}{_rig_text(opts)}.", "", "## Claims", "",
              md_table(["claim", "holds", "evidence"], [[c, "yes" if ok else "NO", ev] for c, ok, ev in claims])]
    report += ["", "## Table 1", "", _table_markdown(rows), _design_section(opts)]
    if sens:
        report.append(_sensitivity_markdown(sens))
    report.append(f"Wall time {time.perf_counter() - start:.1f} s.\n")
    write_text(out / "report.md", "\n".join(report))
    log(f"wrote {out}/ (table1.json/csv/md, fig3-6, report.md) in {time.perf_counter() - start:.1f} s")
    return table

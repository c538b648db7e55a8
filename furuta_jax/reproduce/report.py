"""The text of ``furuta-jax reproduce``: Table 1 (markdown, CSV), the claims and the report's sections.

Everything here formats numbers computed by :mod:`furuta_jax.reproduce` from the
simulations (rows as returned by :func:`furuta_jax.sim.metrics.result_records`, with
``controller`` and ``ic``); only the paper's own Table 1 (:mod:`furuta_jax.model.paper`) is quoted.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from furuta_jax.model import paper
from furuta_jax.model.linear import linearize, paper_lqr_gain, sliding_poles, static_offset
from furuta_jax.output.markdown import table as md_table
from furuta_jax.sim.metrics import INDEX_NAMES
from furuta_jax.controllers.observer import ASSIGNMENTS, observer_poles
from furuta_jax.model.params import FurutaParams
from furuta_jax.controllers.registry import controller_label

__all__ = ["ARM_REGULATED", "INDEX_UNITS", "TO_EVENT", "table_markdown", "csv_rows", "claims", "design_section", "sensitivity_markdown",
           "offset_section", "j2_markdown", "comparison_markdown", "late_max_phi1", "fmt", "nodist_section",
           "budget_section"]

ARM_REGULATED = 0.1
"""Late max |phi1| (rad) below which the arm counts as regulated in the claims."""
_AXES = ("phi1", "phi2")
INDEX_UNITS = {"IAE": "rad s", "ITAE": "rad s^2", "ISE": "rad^2 s", "ITSE": "rad^2 s^2"}
"""Units of the Table 1 indices of an angle (rad): integrals of |e|, t |e|, e^2, t e^2 over time (s)."""
TO_EVENT = "to event"
"""The mark of an index of a run that ended in an event (diverged, singular, ...): it covers [0, t_event] only."""


def fmt(x: float | None) -> str:
    """A number with 4 significant digits ('-' for None)."""
    return "-" if x is None else f"{x:.4g}"


def _values(r) -> list[float]:
    return [r[a][n] for a in _AXES for n in INDEX_NAMES]


def _index_head() -> list[str]:
    return [f"{a} {n} ({INDEX_UNITS[n]})" for a in _AXES for n in INDEX_NAMES]


def _cut(r) -> bool:
    """Whether a row's run ended in an event, its indices then integrated up to it."""
    return r.get("t_event") is not None


def _cells(r, values) -> list[str]:
    """Index cells of a row, each marked :data:`TO_EVENT` when the run ended in an event."""
    mark = f" ({TO_EVENT})" if _cut(r) else ""
    return [fmt(v) + mark for v in values]


def _to_event_note(rows) -> str:
    if not any(_cut(r) for r in rows):
        return ""
    return (f"\nIndices marked ({TO_EVENT}) are integrated over [0, t_event] only: the run ended there (status), so "
            "they are not comparable with those of a run over the whole horizon and may look better than a "
            "stabilized run's.\n")


def table_markdown(rows) -> str:
    """Table 1: ours, the paper's and the ratio, one line each per controller and IC, with the time of the
    run's event (s; '-' for none) and its max |u| (N m); a failed run's indices are marked :data:`TO_EVENT`."""
    head = ["controller", "IC", "status", "t_event (s)", "max |u| (N m)"] + _index_head()
    lines = []
    for r in rows:
        label = controller_label(r["controller"])
        vals = _values(r)
        lines.append([f"{label} (ours)", r["ic"], r["status"], fmt(r.get("t_event")), fmt(r.get("max_abs_u")),
                      *_cells(r, vals)])
        if r.get("paper"):
            pub = _values(r["paper"])
            lines.append([f"{label} (paper)", r["ic"], "", "", "", *(fmt(v) for v in pub)])
            lines.append(["ratio ours/paper", r["ic"], "", "", "", *_cells(r, [v / p for v, p in zip(vals, pub)])])
    return md_table(head, lines) + "\n" + _to_event_note(rows)


def comparison_markdown(rows, other, label: str) -> str:
    """Table 1 indices of ``rows`` next to those of ``other`` (same controllers and ICs), e.g.
    disturbances on vs off, or the paper's setting vs the budget; ``label`` names ``other``."""
    by = {(r["controller"], r["ic"]): r for r in other}
    head = ["controller", "IC", "run", "status", "t_event (s)", "max |u| (N m)"] + _index_head()
    lines = []
    for r in rows:
        o = by.get((r["controller"], r["ic"]))
        lines.append([controller_label(r["controller"]), r["ic"], "as in Table 1", r["status"], fmt(r.get("t_event")),
                      fmt(r["max_abs_u"]), *_cells(r, _values(r))])
        if o is not None:
            lines.append(["", "", label, o["status"], fmt(o.get("t_event")), fmt(o["max_abs_u"]), *_cells(o, _values(o))])
    return md_table(head, lines) + "\n" + _to_event_note(list(rows) + list(other))


def nodist_section(rows, nodist) -> str:
    """Table 1 next to the same runs without the external disturbances."""
    return "\n".join(["## Table 1 without the external disturbances", "",
                      "The same runs with d_c1 = d_c2 = 0 (the parameter variations stay):", "",
                      comparison_markdown(rows, nodist, "no disturbance")])


def budget_section(rows, budget_rows, budget, note: str = "") -> str:
    """Table 1 next to the same runs at the stated ``budget`` (:class:`~furuta_jax.rig.RigSettings`);
    ``note``: a sentence on the accuracy of the runs."""
    return "\n".join(["## Table 1 at a stated budget", "",
                      f"Torque limit u_max = {budget.u_max:g} N m, sampled-data control at Ts = {budget.ts * 1e3:g} ms "
                      f"(zero-order hold), encoders of {budget.encoder_counts} counts per revolution, Gaussian angle "
                      f"noise of std {budget.noise_std:.3g} rad (one count, seed {budget.noise_seed}), velocities from "
                      "the filtered difference of the readings; everything else as above. Files: "
                      "table1_budget.{json,csv,md}, fig3_ic1_budget.png ... fig6_phase_budget.png. Max |u| is the "
                      f"applied torque.{' ' + note if note else ''}", "", comparison_markdown(rows, budget_rows, "budget")])


def csv_rows(rows):
    """(header, body) of table1.csv: ours, the paper's and the ratio per index."""
    header = ["controller", "ic", "status", "t_event_s", "max_abs_u_Nm"]
    header += [f"{a}_{n}{suffix}" for suffix in ("", "_paper", "_ratio") for a in _AXES for n in INDEX_NAMES]
    body = []
    for r in rows:
        vals = _values(r)
        pub = _values(r["paper"]) if r.get("paper") else [None] * len(vals)
        ratio = [v / p if p else None for v, p in zip(vals, pub)]
        body.append([r["controller"], r["ic"], r["status"], r["t_event"], r["max_abs_u"], *vals,
                     *["" if p is None else p for p in pub], *["" if q is None else q for q in ratio]])
    return header, body


def late_max_phi1(result) -> np.ndarray | None:
    """max |phi1| (rad) over the second half of each recorded trajectory (None without a trajectory)."""
    if result.trajectory is None:
        return None
    t, z = np.asarray(result.trajectory.t), np.asarray(result.trajectory.z)
    late = t >= t[..., -1:] / 2
    return np.max(np.where(late, np.abs(z[..., 0]), 0.0), axis=-1)


def _final_state(result, i: int) -> str:
    z = np.asarray(result.final_z)[i]
    return f"final |phi2| = {abs(z[2]):.3g} rad, max |rate| = {max(abs(z[1]), abs(z[3])):.3g} rad/s"


def claims(rows, results) -> list[tuple[str, bool, str]]:
    """(claim, holds, evidence) for each of the paper's claims, graded from ``rows`` and the
    NDO-SMC's recorded ``results["ndo_smc"]`` (leading axis IC-(1), IC-(2))."""
    by = {(r["controller"], r["ic"]): r for r in rows}
    n1, n2 = by[("ndo_smc", "IC1")], by[("ndo_smc", "IC2")]
    c1, c2 = by[("coupled_smc", "IC1")], by[("coupled_smc", "IC2")]
    out = []
    ok = n1["status"] == "stabilized" and n2["status"] == "stabilized"
    out.append(("NDO-SMC stabilizes IC-(1) and IC-(2) under the parameter variations and disturbances", ok,
                f"IC-(1): {n1['status']} ({_final_state(results['ndo_smc'], 0)}); "
                f"IC-(2): {n2['status']} ({_final_state(results['ndo_smc'], 1)})"))
    ev = f" at t = {c2['t_event']:.4g} s" if c2["t_event"] is not None else ""
    out.append(("Coupled SMC fails on IC-(2)", c2["status"] != "stabilized", f"coupled SMC on IC-(2): {c2['status']}{ev}"))
    ratios = {n: c1["phi1"][n] / n1["phi1"][n] for n in INDEX_NAMES}
    printed = {n: paper.TABLE1[("coupled_smc", "IC1")]["phi1"][n] / paper.TABLE1[("ndo_smc", "IC1")]["phi1"][n]
               for n in INDEX_NAMES}
    out.append(("NDO-SMC's phi1 indices are as much smaller than coupled SMC's on IC-(1) as the paper reports "
                "(coupled/NDO ratio at least the paper's for every index)",
                all(ratios[n] >= printed[n] for n in INDEX_NAMES),
                "coupled/NDO ratio: " + ", ".join(f"{n} {r:.3g}x" for n, r in ratios.items())
                + " (paper: " + ", ".join(f"{n} {r:.3g}x" for n, r in printed.items()) + ")"))
    late = late_max_phi1(results["ndo_smc"])
    if late is not None:
        out.append((f"NDO-SMC regulates the arm under the disturbance (max |phi1| over the second half of the run "
                    f"<= {ARM_REGULATED:g} rad on both ICs)", bool(np.all(late <= ARM_REGULATED)),
                    f"max |phi1| over the second half: IC-(1) {late[0]:.3g} rad, IC-(2) {late[1]:.3g} rad"))
    return out


def _poles_text(ps, digits: int = 4) -> str:
    return ", ".join(f"{p.real:.{digits}g}{p.imag:+.3g}j" if abs(p.imag) > 1e-9 else f"{p.real:.{digits}g}" for p in ps)


def design_section(K_name: str, assignment: str) -> str:
    """The nominal parameters, both sliding surfaces with their poles and the observer poles."""
    nominal = FurutaParams.paper()
    A, B = (np.asarray(m) for m in linearize(nominal))
    err = max(np.max(np.abs(A - paper.A)) / np.max(np.abs(paper.A)), np.max(np.abs(B - paper.B)) / np.max(np.abs(paper.B)))
    lines = ["## Model and design", "",
             "Nominal parameters (from (32), uniform-rod closure J2 = m2 l2^2/3): "
             + ", ".join(f"{k} = {v:.6g}" for k, v in nominal.as_dict().items()),
             f"(SI units). Their linearization reproduces (32): max relative difference {err:.2e}.", ""]
    body = [[name, *(f"{k:.4g}" for k in K), _poles_text(np.asarray(sliding_poles(paper.A, paper.B, K)))]
            for name, K in (("printed K", paper.K), ("K_LQR of printed Q, R", paper_lqr_gain()))]
    lines += [md_table(["sliding surface", "K1", "K2", "K3", "K4", "sliding-mode poles (rad/s)"], body)]
    lines += ["", f"This run uses the {'printed K' if K_name == 'printed' else 'K_LQR'} for the NDO-SMC and K_LQR for "
              "the LQR baseline.", ""]
    body = []
    for a in ASSIGNMENTS:
        poles = observer_poles(paper.P_GAINS, a)
        mark = " (this run)" if a == assignment else ""
        body.append([f"{a}{mark}", _poles_text(poles[:2]), _poles_text(poles[2:]), f"{1.0 / float(np.min(np.abs(poles.real))):.3g}"])
    lines += [md_table(["observer gain assignment", "arm channel poles (rad/s)", "pendulum channel poles (rad/s)",
                        "slowest time constant (s)"], body)]
    lines += ["", "With the as-printed assignment the disturbance estimates converge over tens of seconds, so in "
              "fig5_estimates.png d1hat and d2hat stay far from the lumped disturbances while the velocity estimates "
              "track (their fast poles); the swapped assignment estimates them to within 5 % in under a second (tested)."]
    return "\n".join(lines) + "\n"


_sample = jax.jit(lambda disturbance, t: disturbance(t))  # one program, not one per operation


def offset_section(plant: FurutaParams, disturbance, t_final: float, surfaces: dict[str, Any], ndo_row_ic1,
                   late: dict[str, np.ndarray]) -> str:
    """Why the arm does not come back: the static ratio of a steady disturbance.

    ``surfaces``: {name: K (4,)}; ``late``: {name: late max |phi1| per IC (rad)} measured with
    that surface; ``disturbance``: the configured :class:`~furuta_jax.disturbances.Disturbance`;
    ``ndo_row_ic1``: the NDO-SMC's IC-(1) row of Table 1.
    """
    t = np.linspace(0.0, t_final, 20001)
    d = np.asarray(_sample(disturbance, t))  # (n, 2) rad/s^2
    body, iae_floor = [], {}
    for name, K in surfaces.items():
        s = static_offset(plant, K)
        phi1 = d @ s.arm  # the arm's quasi-static response to the disturbance (rad)
        iae_floor[name] = float(np.mean(np.abs(phi1)) * t_final)
        lt = late.get(name)
        body.append([name, f"{s.tilt[0]:.4g}", f"{s.tilt[1]:.4g}", f"{s.surface_ratio:.4g}", f"{s.arm[0]:.4g}",
                     f"{s.arm[1]:.4g}", f"{np.max(np.abs(phi1)):.3g}", "-" if lt is None else ", ".join(f"{v:.3g}" for v in lt),
                     f"{iae_floor[name]:.3g}"])
    s = static_offset(plant, next(iter(surfaces.values())))
    lines = ["## Why the arm keeps an offset: the static ratio", "",
             "At rest the simulated plant (linearized) holds a steady disturbance d1 in phi1'' only with the pendulum "
             f"tilted by phi2 = {s.tilt[0]:.4g} rad per rad/s^2 (d2 in phi2'': {s.tilt[1]:.4g} rad per rad/s^2), whatever "
             "the controller. On the sliding surface sigma = K1 phi1 + K3 phi2 = 0 that tilt puts the arm at "
             "phi1 = -(K3/K1) phi2. The paper's slowly varying disturbances (0.3 rad/s) are nearly steady, so the arm "
             "follows phi1(t) ~ r1 d_c1(t) + r2 d_c2(t):", "",
             md_table(["sliding surface", "tilt per d1 (rad/(rad/s^2))", "tilt per d2", "-(K3/K1)", "r1 = arm per d1",
                       "r2 = arm per d2", "quasi-static max |phi1| (rad)", "measured late max |phi1| IC-(1), IC-(2) (rad)",
                       f"quasi-static phi1 IAE over {t_final:g} s"], body), "",
             "The offset comes from this ratio, not from the slow sliding-mode poles (which only set how fast the arm "
             "reaches it). A smaller |K3/K1| (K_LQR) shrinks it."]
    printed = paper.TABLE1[("ndo_smc", "IC1")]["phi1"]["IAE"]
    first = next(iter(surfaces))
    lines += ["", f"The IC-(1) row cannot be matched with the printed K under these disturbances: the quasi-static arm "
              f"response alone has phi1 IAE {iae_floor[first]:.3g} over {t_final:g} s ({first}), more than the paper's "
              f"{printed:.4g}; ours is {ndo_row_ic1['phi1']['IAE']:.4g}."]
    return "\n".join(lines) + "\n"


def sensitivity_markdown(sens) -> str:
    """The interpretation-choice sensitivity table (assignment x compensation x Omega x IC)."""
    head = ["assignment", "compensation", "Omega", "IC", "status", "phi1 IAE", "phi1 ITSE", "phi2 IAE", "phi2 ITSE",
            "max abs u (N m)"]
    body = [[s["assignment"], s["compensation"], f"{s['Omega']:g}", s["ic"], s["status"], fmt(s["phi1"]["IAE"]),
             fmt(s["phi1"]["ITSE"]), fmt(s["phi2"]["IAE"]), fmt(s["phi2"]["ITSE"]), fmt(s["max_abs_u"])] for s in sens]
    return "\n".join(["## Sensitivity to the interpretation choices (NDO-SMC)", "", md_table(head, body)]) + "\n"


def j2_markdown(rows) -> str:
    """NDO-SMC status per J2 closure J2 / (m2 l2^2) and IC (rows with ``J2_ratio``)."""
    head = ["J2 / (m2 l2^2)", "J2 (kg m^2)", "IC", "status", "t_event (s)", "phi1 IAE", "phi2 IAE", "max abs u (N m)"]
    body = [[f"{r['J2_ratio']:.4g}", f"{r['J2']:.4g}", r["ic"], r["status"], fmt(r["t_event"]), fmt(r["phi1"]["IAE"]),
             fmt(r["phi2"]["IAE"]), fmt(r["max_abs_u"])] for r in rows]
    text = ["## Sensitivity to the unstated J2 closure (NDO-SMC)", "",
            "(32) fixes four combinations of the five parameters; the closure J2 = ratio m2 l2^2 picks the rest "
            "(`FurutaParams.paper(J2_ratio=...)`; 1/3, a uniform rod, is the default). Each plant below reproduces (32) "
            "and gets the paper's variations.", "", md_table(head, body)]
    return "\n".join(text) + "\n"

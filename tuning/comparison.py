"""``comparison.md`` of a tuning run: gains, sliding surface, per-set summaries and per-case tables.

:func:`comparison_markdown` renders what :mod:`tuning.report` evaluated (no simulation here).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from furuta_jax.model import paper
from furuta_jax.controllers import NdoSmc
from furuta_jax.model.linear import paper_lqr_gain, sliding_poles
from furuta_jax.output.markdown import table as md_table
from furuta_jax.controllers.observer import observer_poles

__all__ = ["comparison_markdown", "search_method", "fmt", "pole_text"]


def fmt(v, digits=4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def pole_text(values) -> str:
    return ", ".join(f"{complex(p).real:.4g}{complex(p).imag:+.4g}j" if abs(complex(p).imag) > 1e-9 else f"{complex(p).real:.4g}"
                     for p in values)


def _K_section(controllers: dict[str, NdoSmc], lqr_weights) -> list[str]:
    K_lqr = paper_lqr_gain()
    rows = {"printed K (paper)": np.asarray(paper.K), "K_LQR (paper Q, R)": np.asarray(K_lqr)}
    rows.update({f"{k} K": np.asarray(c.K) for k, c in controllers.items() if k not in ("paper", "K_LQR")})
    lines, body = ["## Sliding surface K", ""], []
    for name, K in rows.items():
        d1 = np.linalg.norm(K - paper.K) / np.linalg.norm(paper.K)
        d2 = np.linalg.norm(K - np.asarray(K_lqr)) / np.linalg.norm(K_lqr)
        poles = np.asarray(sliding_poles(jnp.asarray(paper.A), jnp.asarray(paper.B), jnp.asarray(K)))
        body.append([name, *(f"{k:.4g}" for k in K), f"{d1:.3f}", f"{d2:.3f}", pole_text(poles)])
    lines += [md_table(["K", "K1", "K2", "K3", "K4", "rel. distance to printed K", "rel. distance to K_LQR", "sliding-mode poles (rad/s)"], body), ""]
    lines.append("Distances are ||K - K_ref|| / ||K_ref||; sliding-mode poles are those of the ideal sliding motion on "
                 "K z = 0 with the paper's (A, B) (`furuta_jax.sliding_poles`).")
    if lqr_weights:
        lines += ["", "Tuned LQR weights: Q = diag(" + ", ".join(f"{q:.4g}" for q in lqr_weights["Q"]) +
                  f"), R = {lqr_weights['R']:.4g} (paper: Q = diag(0.1, 0.001, 0.01, 0.005), R = 12; only Q / R matters)."]
    lines.append("")
    return lines


def _spec_line(name, spec) -> str:
    return (f"{name.capitalize()}: |phi1(0)| in [{spec.phi1_min:.3g}, {spec.phi1_max:.3g}], |phi2(0)| in [{spec.phi2_min:.3g}, "
            f"{spec.phi2_max:.3g}] rad, rates within +-{spec.rate_max:g} rad/s, parameters within +-{spec.spread:g} x the "
            "paper's variations.")


def search_method(cfg) -> str:
    """The search that made a result, in words: its strategy, coordinates and step budget."""
    adam = f"{cfg.optimizer} (lr {cfg.learning_rate:g}, {cfg.schedule}, clip {cfg.clip}), {cfg.grad_mode}-mode gradients"
    cma = f"CMA-ES (population {cfg.starts}, initial step {cfg.sigma:g}) in the {cfg.space} coordinates"
    return {"adam": f"{adam}, {cfg.steps} steps",
            "multistart": f"{cfg.starts} {adam} runs from spread starts (spread {cfg.sigma:g}), {cfg.steps} steps",
            "cmaes": f"{cma}, at most {cfg.steps} generations",
            "cmaes+adam": f"{cma}, then {adam}; at most {cfg.steps} generations and steps in all"}[cfg.search]


def comparison_markdown(cfg, param, controllers: dict[str, NdoSmc], records: dict[str, dict[str, list]],
                        summaries: dict[str, dict], cases: dict[str, list], best: dict, elapsed: float,
                        map_result: dict | None, lqr_weights: dict | None, command: str | None = None,
                        ref_check: dict | None = None) -> str:
    names = list(controllers)
    lines = ["# Tuning: paper gains vs tuned gains", ""]
    if command:
        lines += ["Made by:", "", "```", command, "```", ""]
    lines += [f"Tuned: {', '.join(param.names)}; starting K: {cfg.K if isinstance(cfg.K, str) else 'given'}; "
              f"{search_method(cfg)}; best training loss {best['loss']:.6g} at step {best['step']} "
              f"({elapsed:.0f} s).",
              f"Objective per case: {cfg.weights['phi1']:g} ITSE(phi1) + {cfg.weights['phi2']:g} ITSE(phi2)"
              + (f" + {cfg.weights['effort']:g} effort" if cfg.weights["effort"] else "")
              + (f" + {cfg.weights['chattering']:g} chattering" if cfg.weights["chattering"] else "")
              + f"; a failed case costs {cfg.penalty:g} (1 + log(1 + |z_end / z_settle|^2)).",
              f"Simulation: {cfg.solver}, dt = {cfg.dt:g} s, horizon {cfg.t_final:g} s{cfg.rig.describe()}, paper's disturbances "
              f"{'on' if cfg.case_spec().disturbance else 'off'}; training: {cfg.train_cases} cases (seed {cfg.train_seed}"
              f"{', with IC-(1) and IC-(2) on the varied plant' if cfg.include_paper_cases else ''})"
              + (f" + {cfg.hard_train_cases} hard ones" if cfg.hard_train_cases else "")
              + f", held-out: {cfg.heldout_cases} cases (seed {cfg.heldout_seed}, disjoint)"
              + (f" + {cfg.hard_heldout_cases} hard ones" if cfg.hard_heldout_cases else "") + ".",
              _spec_line("cases", cfg.case_spec()) + (" " + _spec_line("hard cases", cfg.case_spec("hard_cases"))
                                                      if cfg.hard_train_cases or cfg.hard_heldout_cases else ""), ""]
    lines += ["## Gains", ""]
    body = []
    for g in ("p1", "p2", "p3", "p4", "c1", "c2", "gamma", "Omega"):
        vals = []
        for c in controllers.values():
            v = {"c1": c.c1, "c2": c.c2, "gamma": c.gamma, "Omega": c.Omega}.get(g)
            v = c.p[int(g[1]) - 1] if g.startswith("p") else v
            vals.append(f"{float(v):.5g}")
        body.append([f"{g}{' (tuned)' if g in param.names else ''}", *vals])
    body.append(["observer poles (rad/s)", *(pole_text(observer_poles(c.p, c.assignment)) for c in controllers.values())])
    lines.append(md_table(["gain", *names], body))
    lines.append("")
    lines += _K_section(controllers, lqr_weights)
    for set_name, title in (("train", "(a) Training cases"), ("heldout", "(b) Held-out cases")):
        s = summaries[set_name]
        lines += [f"## {title}", "",
                  f"{s['n']} cases; means over the {s['common']} cases that the paper's and the tuned gains both stabilize"
                  + "".join(f" ({n}: over the {s[n]['n_mean']} of them it stabilizes)" for n in names
                            if s[n]["n_mean"] != s["common"]) + ".", ""]
        body = []
        rows = [("stabilized", "stabilized", None), ("mean ITSE phi1 (rad^2 s^2)", "mean_itse_phi1", 4),
                ("mean ITSE phi2 (rad^2 s^2)", "mean_itse_phi2", 4), ("mean objective J", "mean_J", 4),
                ("mean IAE phi1 (rad s)", "mean_iae_phi1", 4), ("mean IAE phi2 (rad s)", "mean_iae_phi2", 4),
                ("max max|u| (N m)", "max_abs_u", 4), ("mean chattering TV(u)/T (N m/s)", "mean_chattering", 4),
                ("cases lost vs paper", "lost_vs_paper", None), ("cases gained vs paper", "gained_vs_paper", None),
                ("mean ITSE phi1 over its own stabilized cases", "own_mean_itse_phi1", 4),
                ("worst stabilized case (largest J)", "worst_case", None), ("its J", "worst_J", 4),
                ("failed cases", "failed_cases", None)]
        for label, key, d in rows:
            vals = [s[n][key] for n in names]
            vals = [(f"{v}/{s['n']}" if key == "stabilized" else (", ".join(map(str, v)) or "none") if isinstance(v, list) else fmt(v, d))
                    for v in vals]
            body.append([label, *vals])
        lines.append(md_table(["", *names], body))
        red = [(k, s.get(f"reduction_{k}")) for k in ("itse_phi1", "itse_phi2", "J")]
        label = {"itse_phi1": "mean ITSE phi1", "itse_phi2": "mean ITSE phi2", "J": "mean J"}
        lines += ["", "Tuned vs paper (common cases): " + "; ".join(
            f"{label[k]} -" if v is None else f"{label[k]} {100 * v:.1f} % lower" if v >= 0 else f"{label[k]} {-100 * v:.1f} % higher"
            for k, v in red) + ".", ""]
        for n in names:
            vs = s[n].get("vs_tuned")
            if vs and vs["n"]:
                lines += [f"Tuned vs {n} on the {vs['n']} cases both stabilize: mean ITSE phi1 {vs['mean_itse_phi1_tuned']:.4g} "
                          f"(tuned) vs {vs[f'mean_itse_phi1_{n}']:.4g} ({n}); mean J {vs['mean_J_tuned']:.4g} vs "
                          f"{vs[f'mean_J_{n}']:.4g}.", ""]
        lines += ["Per case (ITSE phi1 / ITSE phi2 / status):", ""]
        body = []
        for i, case in enumerate(cases[set_name]):
            cells = []
            for n in names:
                r = records[set_name][n][i]
                cells.append(f"{r['itse_phi1']:.4g} / {r['itse_phi2']:.3g}" + ("" if r["status"] == "stabilized" else f" **{r['status']}**"))
            ic = "[" + ", ".join(f"{v:.3g}" for v in case["ic"]) + "]"
            if i >= (cfg.train_cases if set_name == "train" else cfg.heldout_cases):
                ic += " (hard)"
            body.append([i, ic, f"{case['scale'].get('m2', 1.0):.3f}", *cells])
        lines += [md_table(["#", "ic", "scale m2", *names], body), ""]
    lines += ["## Stability map", ""]
    if map_result:
        lines += [f"Stabilized fraction of a {map_result['grid']} x {map_result['grid']} (phi1(0), phi2(0)) map on the paper's "
                  f"varied plant ({map_result['source']}, horizon {map_result['t_final']:g} s): " +
                  ", ".join(f"{n} {100 * map_result[n]:.1f} %" for n in names if n in map_result), ""]
    else:
        lines += ["Not computed (map_grid = 0).", ""]
    if ref_check:
        lines += ["## Solver check", "", "Objective J of the first two training cases with the run's solver "
                  f"({cfg.solver}, dt = {cfg.dt:g} s) vs the classic-RK4 reference:", ""]
        body = [[n, f"{r['dt']:.3g}", ", ".join(f"{v:.6g}" for v in r["J_fast"]), ", ".join(f"{v:.6g}" for v in r["J_reference"]),
                 fmt(r["max_rel_diff_J"], 3), ", ".join(r["status_reference"])] for n, r in ref_check.items()]
        lines += [md_table(["controller", "reference dt (s)", "J (run's solver)", "J (reference)",
                            "max rel. difference (stabilized cases)", "status (reference)"], body), ""]
    return "\n".join(lines) + "\n"

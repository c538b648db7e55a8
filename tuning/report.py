"""Results of a tuning run: ``tuned.json``, ``comparison.md`` and ``loss.png``.

The comparison simulates the paper's gains (printed K, p = (600, 28000, 50, 1500),
c1 = 15, c2 = 10, gamma = 0.5), the starting gains when they differ (e.g. K_LQR) and the
tuned gains on (a) the training cases and (b) the seeded held-out cases, with the run's
simulation settings. Means of the indices are taken over the cases that both the paper's
and the tuned gains stabilize (so a failure never enters a mean; the starting gains'
means are over those of them they stabilize too); the stabilized counts and the cases a
controller loses relative to the paper's gains are listed separately.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax import paper
from furuta_jax.controllers import DEFAULT_OMEGA, NdoSmc
from furuta_jax.linear import paper_lqr_gain
from furuta_jax._figure import FigureOptions, save_figure
from furuta_jax.io import write_json, write_text
from furuta_jax.linear import sliding_poles
from furuta_jax.markdown import table as md_table
from furuta_jax.observer import observer_poles
from furuta_jax.params import FurutaParams, PAPER_VARIATION
from furuta_jax.simulation import STABILIZED, STATUS_NAMES, SimConfig, simulate_batch
from tuning.cases import as_arrays
from tuning.parametrization import K_NAMES, LQR_NAMES, Parametrization, from_unconstrained

__all__ = ["evaluate_controller", "summarize", "tuned_gains", "write_results", "plot_history", "comparison_markdown",
           "map_fraction"]

MAP_BATCH = 256


def evaluate_controller(controller: NdoSmc, cases, config: SimConfig, weights, nominal=None) -> list[dict[str, Any]]:
    """One record per case (scales of ``nominal``): status, ITSE/IAE of phi1 and phi2, objective J, max |u|, chattering."""
    params, z0, dist = as_arrays(cases, nominal)
    r = simulate_batch(controller, params, jnp.asarray(z0), config, disturbance=jnp.asarray(dist))
    m = np.asarray(r.metrics)
    out = []
    for i in range(m.shape[0]):
        itse1, itse2 = float(m[i, 0, 3]), float(m[i, 1, 3])
        J = weights["phi1"] * itse1 + weights["phi2"] * itse2 + weights["effort"] * float(r.effort[i]) \
            + weights["chattering"] * float(r.chattering[i])
        out.append({"status": STATUS_NAMES[int(r.status[i])], "itse_phi1": itse1, "itse_phi2": itse2, "J": J,
                    "iae_phi1": float(m[i, 0, 0]), "iae_phi2": float(m[i, 1, 0]), "max_abs_u": float(r.max_abs_u[i]),
                    "chattering": float(r.chattering[i])})
    return out


def summarize(records: dict[str, list[dict[str, Any]]], reference: str = "paper", tuned: str = "tuned") -> dict[str, Any]:
    """Per-controller counts and means; lost/gained cases vs ``reference``.

    Means are over the cases that both ``reference`` and ``tuned`` stabilize (``common``);
    any other controller's means are over those of them it stabilizes too (``n_mean``).
    """
    names = list(records)
    n = len(records[reference])
    ok = {k: [r["status"] == "stabilized" for r in v] for k, v in records.items()}
    pair = [reference] + ([tuned] if tuned in records else [])
    common = [i for i in range(n) if all(ok[k][i] for k in pair)]
    out: dict[str, Any] = {"n": n, "common": len(common)}
    for k in names:
        recs = records[k]
        mine = [i for i in common if ok[k][i]]
        s = {"stabilized": int(sum(ok[k])), "n_mean": len(mine),
             "lost_vs_paper": [i for i in range(n) if ok[reference][i] and not ok[k][i]],
             "gained_vs_paper": [i for i in range(n) if ok[k][i] and not ok[reference][i]]}
        for key in ("itse_phi1", "itse_phi2", "J", "iae_phi1", "iae_phi2", "chattering"):
            s[f"mean_{key}"] = float(np.mean([recs[i][key] for i in mine])) if mine else None
        s["max_abs_u"] = float(np.max([recs[i]["max_abs_u"] for i in mine])) if mine else None
        out[k] = s
    if common and tuned in records:
        for key in ("itse_phi1", "itse_phi2", "J"):
            ref = out[reference][f"mean_{key}"]
            out[f"reduction_{key}"] = float(1.0 - out[tuned][f"mean_{key}"] / ref) if ref else None
    for k in names:
        if k in (reference, tuned) or tuned not in records:
            continue
        both = [i for i in range(n) if ok[k][i] and ok[tuned][i]]
        out[k]["vs_tuned"] = {"n": len(both), **{f"mean_{key}_{who}": (float(np.mean([records[who][i][key] for i in both])) if both else None)
                                                 for key in ("itse_phi1", "J") for who in (k, tuned)}}
    return out


def tuned_gains(controller: NdoSmc, cfg, param: Parametrization) -> dict[str, Any]:
    """The flat gains of ``furuta-jax evaluate --gains`` for a controller."""
    g: dict[str, Any] = {f"p{i + 1}": float(controller.p[i]) for i in range(4)}
    g.update(c1=float(controller.c1), c2=float(controller.c2), gamma=float(controller.gamma))
    K_changed = any(n in K_NAMES or n in LQR_NAMES for n in param.names) or not np.allclose(controller.K, paper.K, rtol=0, atol=0)
    if K_changed:
        g["K"] = [float(k) for k in controller.K]
    if "Omega" in param.names or float(controller.Omega) != DEFAULT_OMEGA:
        g["Omega"] = float(controller.Omega)
    if controller.assignment != "as_printed":
        g["assignment"] = controller.assignment
    if controller.compensation != "consistent":
        g["compensation"] = controller.compensation
    return g


def map_fraction(controllers: dict[str, NdoSmc], grid: int, config: SimConfig) -> dict[str, Any] | None:
    """Stabilized fraction over a grid x grid (phi1, phi2) map on the paper's varied plant.

    The grid is the ``furuta-jax map`` one (``furuta_jax.maps.MapSpec``) when that module
    is present, else the same default ranges (phi1 in [-pi, pi], phi2 in [-pi/2, pi/2],
    rates 0). Returns ``None`` for ``grid < 2``.
    """
    if grid < 2:
        return None
    try:
        from furuta_jax.maps import MapSpec

        ics = np.asarray(MapSpec(grid=grid).validate().initial_conditions(), dtype=float)
        source = "furuta_jax.maps.MapSpec grid"
    except Exception:  # the map command is optional here
        x = np.linspace(-math.pi, math.pi, grid)
        y = np.linspace(-math.pi / 2, math.pi / 2, grid)
        X, Y = np.meshgrid(x, y)
        ics = np.stack([X.ravel(), 0 * X.ravel(), Y.ravel(), 0 * X.ravel()], axis=1)
        source = "own grid (furuta_jax.maps not available)"
    varied = FurutaParams.paper().scaled(PAPER_VARIATION)
    n = ics.shape[0]
    batch = min(MAP_BATCH, n)
    padded = -(-n // batch) * batch
    z0 = np.concatenate([ics, np.zeros((padded - n, 4))])
    out: dict[str, Any] = {"grid": grid, "points": n, "source": source, "t_final": config.t_final}
    for name, ctrl in controllers.items():
        status = []
        for i in range(0, padded, batch):
            params = FurutaParams(**{f: jnp.full((batch,), getattr(varied, f)) for f in ("m2", "l1", "l2", "J1", "J2", "g")})
            r = simulate_batch(ctrl, params, jnp.asarray(z0[i : i + batch]), config)
            status.append(np.asarray(r.status))
        status = np.concatenate(status)[:n]
        out[name] = float(np.mean(status == STABILIZED))
    return out


def reference_check(controllers: dict[str, NdoSmc], cases, config: SimConfig, weights, nominal=None) -> dict[str, Any]:
    """ITSE from the run's solver vs the classic-RK4 reference on ``cases`` (relative differences).

    The reference step is 5e-5 s or less (RK4 stability at the observer's stiffest pole,
    rounded to divide the horizon), so a tuned gain set cannot owe its score to the
    integration error of the fast solver.
    """
    out: dict[str, Any] = {}
    for name, ctrl in controllers.items():
        fastest = float(np.max(np.abs(observer_poles(ctrl.p, ctrl.assignment))))
        dt_max = min(5e-5, 0.5 * 2.78 / fastest)
        n = int(math.ceil(config.t_final / dt_max))
        ref = SimConfig(t_final=config.t_final, dt=config.t_final / n, chunk=n, criteria=config.criteria,
                        disturbance=config.disturbance)
        fast = evaluate_controller(ctrl, cases, config, weights, nominal)
        slow = evaluate_controller(ctrl, cases, ref, weights, nominal)
        both = [(a, b) for a, b in zip(fast, slow) if a["status"] == b["status"] == "stabilized"]
        out[name] = {"dt": ref.dt, "status_fast": [r["status"] for r in fast], "status_reference": [r["status"] for r in slow],
                     "J_fast": [r["J"] for r in fast], "J_reference": [r["J"] for r in slow],
                     "status_agree": all(a["status"] == b["status"] for a, b in zip(fast, slow)),
                     "max_rel_diff_J": float(max(abs(a["J"] - b["J"]) / abs(b["J"]) for a, b in both)) if both else None}
    return out


# ----------------------------------------------------------------------------- figure


def plot_history(history: Sequence[dict[str, Any]], names: Sequence[str], path, *, dpi: int | None = None) -> Path:
    """loss.png: the loss over the steps (failed steps marked) and each gain relative to its start
    (``path``: .png, .svg or .pdf; ``dpi``: dots per inch, default ``furuta_jax._figure.DEFAULT_DPI``)."""
    from furuta_jax._figure import subplots

    steps = np.array([h["step"] for h in history])
    loss = np.array([np.nan if h["loss"] is None else h["loss"] for h in history], dtype=float)
    failed = np.array([h["failed"] for h in history])
    rejected = np.array([bool(h.get("rejected", False)) for h in history])
    fig, (ax1, ax2) = subplots(2, 1, figsize=(7, 6.5), sharex=True)
    ax1.semilogy(steps[~rejected], loss[~rejected], "-", color="C0", label="training loss (accepted steps)")
    if np.any(failed > 0):
        ax1.semilogy(steps[failed > 0], loss[failed > 0], "x", color="C3", label="some case failed")
    if np.any(rejected):
        ax1.semilogy(steps[rejected], loss[rejected], "o", mfc="none", color="C1", label="step taken back (guard)")
    ax1.set_ylabel("loss (mean over training cases)")
    ax1.legend(loc="best")
    ax1.grid(True, which="both", alpha=0.3)
    for i, n in enumerate(names):
        vals = np.array([abs(h["gains"][n]) for h in history])
        ax2.semilogy(steps, vals / vals[0], label=n, color=f"C{i % 10}", linestyle="-" if i < 10 else "--")
    ax2.set_ylabel("|gain| / |starting gain|")
    ax2.set_xlabel("step")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(loc="best", ncol=4, fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi)


# ----------------------------------------------------------------------------- markdown


def _fmt(v, digits=4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _poles(values) -> str:
    return ", ".join(f"{complex(p).real:.4g}{complex(p).imag:+.4g}j" if abs(complex(p).imag) > 1e-9 else f"{complex(p).real:.4g}"
                     for p in values)


def _K_section(controllers: dict[str, NdoSmc], lqr_weights) -> list[str]:
    K_lqr = paper_lqr_gain()
    rows = {"printed K (paper)": np.asarray(paper.K), "K_LQR (paper Q, R)": np.asarray(K_lqr)}
    rows.update({f"{k} K": np.asarray(c.K) for k, c in controllers.items() if k != "paper"})
    lines, body = ["## Sliding surface K", ""], []
    for name, K in rows.items():
        d1 = np.linalg.norm(K - paper.K) / np.linalg.norm(paper.K)
        d2 = np.linalg.norm(K - np.asarray(K_lqr)) / np.linalg.norm(K_lqr)
        poles = np.asarray(sliding_poles(jnp.asarray(paper.A), jnp.asarray(paper.B), jnp.asarray(K)))
        body.append([name, *(f"{k:.4g}" for k in K), f"{d1:.3f}", f"{d2:.3f}", _poles(poles)])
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


def comparison_markdown(cfg, param, controllers: dict[str, NdoSmc], records: dict[str, dict[str, list]],
                        summaries: dict[str, dict], cases: dict[str, list], best: dict, elapsed: float,
                        map_result: dict | None, lqr_weights: dict | None, command: str | None = None,
                        ref_check: dict | None = None) -> str:
    names = list(controllers)
    lines = ["# Tuning: paper gains vs tuned gains", ""]
    if command:
        lines += ["Made by:", "", "```", command, "```", ""]
    lines += [f"Tuned: {', '.join(param.names)}; starting K: {cfg.K if isinstance(cfg.K, str) else 'given'}; "
              f"{cfg.optimizer} (lr {cfg.learning_rate:g}, {cfg.schedule}, clip {cfg.clip}), {cfg.steps} steps, "
              f"{cfg.grad_mode}-mode gradients; best training loss {best['loss']:.6g} at step {best['step']} "
              f"({elapsed:.0f} s).",
              f"Objective per case: {cfg.weights['phi1']:g} ITSE(phi1) + {cfg.weights['phi2']:g} ITSE(phi2)"
              + (f" + {cfg.weights['effort']:g} effort" if cfg.weights["effort"] else "")
              + (f" + {cfg.weights['chattering']:g} chattering" if cfg.weights["chattering"] else "")
              + f"; a failed case costs {cfg.penalty:g} (1 + log(1 + |z_end / z_settle|^2)).",
              f"Simulation: {cfg.solver}, dt = {cfg.dt:g} s, horizon {cfg.t_final:g} s, paper's disturbances "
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
    body.append(["observer poles (rad/s)", *(_poles(observer_poles(c.p, c.assignment)) for c in controllers.values())])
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
                ("cases lost vs paper", "lost_vs_paper", None), ("cases gained vs paper", "gained_vs_paper", None)]
        for label, key, d in rows:
            vals = [s[n][key] for n in names]
            vals = [(f"{v}/{s['n']}" if key == "stabilized" else (", ".join(map(str, v)) or "none") if isinstance(v, list) else _fmt(v, d))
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
                 _fmt(r["max_rel_diff_J"], 3), ", ".join(r["status_reference"])] for n, r in ref_check.items()]
        lines += [md_table(["controller", "reference dt (s)", "J (run's solver)", "J (reference)",
                            "max rel. difference (stabilized cases)", "status (reference)"], body), ""]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- all outputs


def write_results(out: Path, cfg, param: Parametrization, train: list, heldout: list, tuned_ctrl: NdoSmc,
                  history: list, best: dict, elapsed: float, *, log: Callable[[str], None] = lambda m: None,
                  command: str | None = None, figure: FigureOptions | None = None) -> dict[str, Any]:
    """Evaluate, then write ``tuned.json``, ``comparison.md`` and ``loss.png`` (``figure``: its format
    and dpi, :class:`furuta_jax._figure.FigureOptions`); return the tuned.json mapping."""
    config = cfg.sim_config()
    controllers = {"paper": cfg.paper_controller()}
    start = cfg.start_controller()
    if not all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(jax.tree_util.tree_leaves(start),
                                                                            jax.tree_util.tree_leaves(controllers["paper"]))):
        controllers["start"] = start
    controllers["tuned"] = tuned_ctrl
    both = train + heldout
    records = {"train": {}, "heldout": {}}
    for name, ctrl in controllers.items():
        recs = evaluate_controller(ctrl, both, config, cfg.weights, cfg.nominal())
        records["train"][name], records["heldout"][name] = recs[: len(train)], recs[len(train):]
    summaries = {k: summarize(records[k]) for k in records}
    map_result = map_fraction(controllers, cfg.map_grid, config) if cfg.map_grid else None
    ref_check = reference_check(controllers, train[:2], config, cfg.weights, cfg.nominal()) if cfg.reference_check else None

    final = {k: float(v) for k, v in from_unconstrained(jnp.asarray(np.array(best["theta"])), param).items()}
    lqr_weights = None
    if param.lqr:
        Q, R = cfg.start_Q()
        lqr_weights = {"Q": [final.get(f"q{i + 1}", float(Q[i, i])) for i in range(4)], "R": final.get("r", R)}
    gains = tuned_gains(tuned_ctrl, cfg, param)
    hist = {
        "tuned": list(param.names),
        "step": [h["step"] for h in history],
        "loss": [h["loss"] for h in history],
        "failed": [h["failed"] for h in history],
        "gains": {n: [h["gains"][n] for h in history] for n in param.names},
        "best_step": best["step"], "best_loss": best["loss"], "best_values": final,
        "seconds": round(elapsed, 1),
    }
    if lqr_weights:
        hist["lqr_weights"] = lqr_weights
    sets = {}
    for k, cases in (("train", train), ("heldout", heldout)):
        sets[k] = {"cases": cases, "summary": summaries[k], "per_case": records[k]}
    if map_result:
        sets["heldout"]["stability_map"] = map_result
    if ref_check:
        sets["train"]["reference_check"] = ref_check
    tuned = {**gains, "history": hist, "train": sets["train"], "heldout": sets["heldout"],
             "config": {**cfg.as_dict(), **({"command": command} if command else {})}}
    write_json(out / "tuned.json", tuned)
    write_text(out / "comparison.md", comparison_markdown(cfg, param, controllers, records, summaries,
                                                          {"train": train, "heldout": heldout}, best, elapsed,
                                                          map_result, lqr_weights, command, ref_check))
    figure = figure or FigureOptions()
    plot_history(history, param.names, figure.path(out, "loss"), dpi=figure.dpi)
    for k in ("train", "heldout"):
        s = summaries[k]
        log(f"{k}: paper {s['paper']['stabilized']}/{s['n']} stabilized, tuned {s['tuned']['stabilized']}/{s['n']}; "
            f"mean ITSE phi1 paper {_fmt(s['paper']['mean_itse_phi1'])} tuned {_fmt(s['tuned']['mean_itse_phi1'])}; "
            f"lost {s['tuned']['lost_vs_paper'] or 'none'}")
    return tuned

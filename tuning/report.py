"""Results of a tuning run: ``tuned.json``, ``comparison.md`` and ``loss.png``.

The comparison simulates the paper's gains (printed K, p = (600, 28000, 50, 1500),
c1 = 15, c2 = 10, gamma = 0.5), the starting gains when they differ (e.g. K_LQR), K_LQR with
the paper's other gains when neither is it, and the tuned gains on (a) the training cases and (b) the seeded held-out cases, with the run's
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

from furuta_jax.model import paper
from furuta_jax.controllers import DEFAULT_OMEGA, NdoSmc
from furuta_jax.model.linear import paper_lqr_gain
from furuta_jax.output.figure import FigureOptions, save_figure
from furuta_jax.output.io import write_json, write_text
from furuta_jax.controllers.observer import observer_poles
from furuta_jax.rig.presets import make_controller
from furuta_jax.model.params import FurutaParams, PAPER_VARIATION
from furuta_jax.sim.simulation import STABILIZED, STATUS_NAMES, SimConfig, simulate_batch
from furuta_jax.tuning.cases import as_arrays
from furuta_jax.tuning.comparison import comparison_markdown, fmt
from furuta_jax.tuning.parametrization import K_NAMES, LQR_NAMES, Parametrization, from_unconstrained

__all__ = ["evaluate_controller", "summarize", "worst_case", "baseline_controllers", "tuned_gains", "write_results", "plot_history", "tuning_subtitle", "comparison_markdown",
           "map_fraction", "grid_status"]

MAP_BATCH = 256


def evaluate_controller(controller: NdoSmc, cases, config: SimConfig, weights, nominal=None) -> list[dict[str, Any]]:
    """One record per case (scales of ``nominal``): status, ITSE/IAE of phi1 and phi2, objective J, max |u|, chattering."""
    params, z0, dist = as_arrays(cases, nominal)
    r = simulate_batch(controller, params, jnp.asarray(z0), config, disturbance_scale=jnp.asarray(dist))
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
        s.update(worst_case(recs))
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


def worst_case(recs: list[dict[str, Any]]) -> dict[str, Any]:
    """The worst case of one controller's records: the failures (indices), and the stabilized case with
    the largest objective J (``worst_case`` index, ``worst_J``, ``worst_itse_phi1`` in rad^2 s^2; ``None``
    when none is stabilized), plus the mean ITSE phi1 over all the cases it stabilizes (``own_mean_itse_phi1``)."""
    ok = [i for i, r in enumerate(recs) if r["status"] == "stabilized"]
    worst = max(ok, key=lambda i: recs[i]["J"]) if ok else None
    return {"failed_cases": [i for i, r in enumerate(recs) if r["status"] != "stabilized"], "worst_case": worst,
            "worst_J": None if worst is None else float(recs[worst]["J"]),
            "worst_itse_phi1": None if worst is None else float(recs[worst]["itse_phi1"]),
            "own_mean_itse_phi1": float(np.mean([recs[i]["itse_phi1"] for i in ok])) if ok else None}


def baseline_controllers(cfg, start: NdoSmc) -> dict[str, NdoSmc]:
    """The reference controllers of a run's comparison: ``paper`` (the paper's gains), ``start`` when it
    differs from them, and ``K_LQR`` (the paper's other gains with K_LQR of the paper's Q, R; no preset)
    when it differs from both."""
    def same(a, b):
        return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(jax.tree_util.tree_leaves(a),
                                                                                 jax.tree_util.tree_leaves(b)))

    out = {"paper": cfg.paper_controller()}
    if not same(start, out["paper"]):
        out["start"] = start
    if cfg.rig.preset is None:
        k_lqr = make_controller("ndo_smc", None, K=np.asarray(paper_lqr_gain(), dtype=float), Omega=cfg.Omega,
                                assignment=cfg.assignment, compensation=cfg.compensation)
        if not any(same(k_lqr, c) for c in out.values()):
            out["K_LQR"] = k_lqr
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
    out: dict[str, Any] = {"grid": grid, "points": ics.shape[0], "source": source, "t_final": config.t_final}
    for name, ctrl in controllers.items():
        out[name] = float(np.mean(grid_status(ctrl, ics, config) == STABILIZED))
    return out


def grid_status(controller: NdoSmc, ics, config: SimConfig, plant: FurutaParams | None = None) -> np.ndarray:
    """Status codes (N,) of ``controller`` from initial states ics (N, 4) (rad, rad/s) on ``plant`` (default:
    the paper's varied plant), in batches of ``MAP_BATCH`` (the last one padded)."""
    plant = FurutaParams.paper().scaled(PAPER_VARIATION) if plant is None else plant
    ics = np.asarray(ics, dtype=float)
    n = ics.shape[0]
    batch = min(MAP_BATCH, n)
    padded = -(-n // batch) * batch
    z0 = np.concatenate([ics, np.zeros((padded - n, 4))])
    params = FurutaParams(**{f: jnp.full((batch,), getattr(plant, f)) for f in ("m2", "l1", "l2", "J1", "J2", "g")})
    status = [np.asarray(simulate_batch(controller, params, jnp.asarray(z0[i : i + batch]), config).status)
              for i in range(0, padded, batch)]
    return np.concatenate(status)[:n]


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


def tuning_subtitle(cfg) -> str:
    """The settings line of a tuning run's figures: the nominal plant (paper's or preset's) the cases
    scale, the rig (:func:`furuta_jax.output.figure.run_subtitle`), the rig draws per case when on."""
    from furuta_jax.output.figure import run_subtitle

    line = run_subtitle(cfg.rig, variations="scaled per case")
    return line + (f", {cfg.rig_draws} rig draws per case" if cfg.rig_draws else "")


def plot_history(history: Sequence[dict[str, Any]], names: Sequence[str], path, *, dpi: int | None = None,
                 subtitle: str | None = None) -> Path:
    """loss.png: the loss over the steps (failed steps marked) and each gain relative to its start
    (``path``: .png, .svg or .pdf; ``dpi``: dots per inch, default ``furuta_jax.output.figure.DEFAULT_DPI``;
    ``subtitle``: the run's settings line on top, :func:`furuta_jax.output.figure.run_subtitle`)."""
    from furuta_jax.output.figure import subplots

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
    if subtitle:
        fig.suptitle(subtitle, fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi)


# ----------------------------------------------------------------------------- all outputs


def search_markdown(search: dict[str, Any] | None) -> str:
    """The comparison.md section of the search: strategy, why it stopped, and the training cases no
    candidate recovers at the torque limit with the torque they need ('' without a search record)."""
    if not search:
        return ""
    lines = ["", "## Search", "",
             f"Search {search['search']}, stopped: {search['stopped']} after {search.get('rollouts', '?')} rollouts."]
    rule = search.get("step_rule")
    if rule:
        lines += ["", f"Step-size rule: {rule['rejected']} of {rule['candidates']} candidates were beyond it (their gains need "
                      f"a step below dt = {rule['dt']:g} s on one of {rule['plants']} plants: the training plants and the "
                      "corners of the parameter box) and were moved onto its bound (CMA-ES) or taken back (Adam); the tuned "
                      f"gains allow {rule['limit_of_tuned_s']:.3g} s."]
    budget = search.get("budget")
    if budget:
        lost = budget["not_recoverable"]
        lines += ["", f"At u_max = {budget['u_max']:g} N m, {len(budget['recoverable'])} training case(s) are recoverable by "
                      f"one of {budget['candidates']} candidates and tuned on; {len(lost)} are not (reported, not optimised):", ""]
        if lost:
            lines += ["| training case | least u_max of the starting gains (N m) | swing-up hand-over recovers it |", "|---|---|---|"]
            for item in lost:
                need = "> 50" if item["needs_u_max"] is None else f"{item['needs_u_max']:.3g}"
                swing = {True: "yes", False: "no", None: "not run"}[item["swing_up_recovers"]]
                lines.append(f"| {item['case']} | {need} | {swing} |")
    return "\n".join(lines) + "\n"


def write_results(out: Path, cfg, param: Parametrization, train: list, heldout: list, tuned_ctrl: NdoSmc,
                  history: list, best: dict, elapsed: float, *, log: Callable[[str], None] = lambda m: None,
                  command: str | None = None, figure: FigureOptions | None = None,
                  search: dict[str, Any] | None = None) -> dict[str, Any]:
    """Evaluate, then write ``tuned.json``, ``comparison.md`` and ``loss.png`` (``figure``: its format
    and dpi, :class:`furuta_jax.output.figure.FigureOptions`); return the tuned.json mapping.

    ``search``: what the search did (strategy, ``stopped``: converged / stalled / budget, rollouts,
    the budget classification of the cases, ...), kept in tuned.json's ``history.search``."""
    config = cfg.sim_config()
    controllers = baseline_controllers(cfg, cfg.start_controller())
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
    if search:
        hist["search"] = search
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
                                                          map_result, lqr_weights, command, ref_check)
               + search_markdown(search))
    figure = figure or FigureOptions()
    plot_history(history, param.names, figure.path(out, "loss"), dpi=figure.dpi,
                 subtitle=tuning_subtitle(cfg))
    for k in ("train", "heldout"):
        s = summaries[k]
        log(f"{k}: paper {s['paper']['stabilized']}/{s['n']} stabilized, tuned {s['tuned']['stabilized']}/{s['n']}; "
            f"mean ITSE phi1 paper {fmt(s['paper']['mean_itse_phi1'])} tuned {fmt(s['tuned']['mean_itse_phi1'])}; "
            f"lost {s['tuned']['lost_vs_paper'] or 'none'}")
    return tuned

"""Region as a target: tune the NDO-SMC (7 gains and K, 11 parameters) at a 2 N m torque budget for a
larger catch region in the (phi2, phi2dot) plane, with a differentiable surrogate of the stabilized
area (``tuning.region``) added to the penalised ITSE objective.

    .venv/bin/python -m experiments.tune_region [--steps 12] [--grid 24] [--band 24]

Objective (minimised): mean penalised loss over the training cases (``tuning.objective``; 6 broad
cases with IC-(1) and IC-(2), 20 s, effort weight 1, penalty 300) + W_REGION (1 - surrogate area),
the surrogate area the mean smooth 'caught' margin over ``--band`` initial states sampled around the
edge of a coarse 12 x 12 map of the starting gains (10 s, the map's defaults: paper's varied plant and
disturbances). Adam on the log gains (lr 0.05), best iterate kept. Afterwards: the (phi2, phi2dot)
maps (``--grid`` per axis, phi2 in [-pi/2, pi/2] rad, phi2dot in [-10, 10] rad/s, 10 s) of the
starting and tuned gains at u_max = 2 N m with their stabilized fractions, checked on the coarse grid
against ``furuta-jax map --u-max 2`` for the paper's gains, and the held-out ITSE (24 cases, 20 s,
u_max = 2 N m) of both. Writes experiments/results/tune_region_umax2_{tuned.json,summary.md} and
docs/img/tune_region_maps.png.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
W_REGION = 500.0
"""Weight of (1 - surrogate area) in the units of J (rad^2 s^2): 1 % more area is worth 5 of mean ITSE."""
U_MAX = 2.0
COARSE = 12


def settings(steps: int) -> dict:
    from furuta_jax.tuning.experiment import COMMON

    return {**COMMON, "tune": ["ndo_smc", "K"], "K": "printed", "u_max": U_MAX, "penalty": 300.0, "train_cases": 6,
            "hard_train_cases": 0, "weights": {"effort": 1.0}, "steps": steps, "map_grid": 0, "reference_check": False}


def map_config(cfg):
    from furuta_jax.sim.simulation import SimConfig

    return SimConfig(t_final=10.0, dt=cfg.dt, solver=cfg.solver, chunk=1000, checkpoint=True,
                     **cfg.rig.sim_kwargs()).validate()


def map_ics(grid: int):
    from furuta_jax.maps import MapSpec

    return np.asarray(MapSpec(axes=("phi2", "phi2dot"), grid=grid).validate().initial_conditions(), float)


def cli_fraction(grid: int) -> float:
    """Stabilized fraction of the paper's gains from ``furuta-jax map --u-max 2`` on the (phi2, phi2dot) grid."""
    from furuta_jax.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "map"
        code = main(["map", "--out", str(out), "--axes", "phi2,phi2dot", "--grid", str(grid), "--u-max", str(U_MAX),
                     "--no-progress"])
        if code:
            raise RuntimeError(f"furuta-jax map failed ({code})")
        summary = json.loads((out / "summary.json").read_text())
    return float(summary["stabilized_fraction"]["ndo_smc"])


def main(argv=None) -> int:
    jax.config.update("jax_enable_x64", True)
    p = argparse.ArgumentParser(prog="experiments/tune_region.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=12, help="Adam steps (default 12)")
    p.add_argument("--grid", type=int, default=24, help="points per axis of the before/after maps (default 24)")
    p.add_argument("--band", type=int, default=24, help="initial states in the band around the edge (default 24)")
    p.add_argument("--w-region", type=float, default=W_REGION,
                   help=f"weight of (1 - surrogate area) in units of J (rad^2 s^2; default {W_REGION:g})")
    p.add_argument("--lr", type=float, default=0.05, help="Adam learning rate in log-gain units (default 0.05)")
    args = p.parse_args(argv)
    import optax

    from furuta_jax.controllers import NdoSmc
    from furuta_jax.model.params import PAPER_VARIATION, FurutaParams
    from furuta_jax.sim.simulation import STABILIZED
    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.loop import build_problem, make_optimizer
    from furuta_jax.tuning.objective import objective
    from furuta_jax.tuning.parametrization import build_controller, to_unconstrained
    from furuta_jax.tuning.region import band_around_edge, region_term
    from furuta_jax.tuning.report import evaluate_controller, grid_status, summarize, tuned_gains

    t0 = time.perf_counter()
    cfg = TuneConfig.from_dict({**settings(args.steps), "learning_rate": args.lr})
    train, heldout = cfg.case_sets()
    problem = build_problem(cfg, train)
    param = cfg.parametrization()
    mcfg = map_config(cfg)
    varied = FurutaParams.paper().scaled(PAPER_VARIATION)
    start = cfg.start_controller()
    coarse = map_ics(COARSE)
    ok0 = grid_status(start, coarse, mcfg) == STABILIZED
    band = jnp.asarray(band_around_edge(coarse, ok0, (COARSE, COARSE), args.band, seed=0))
    print(f"coarse map of the start: {ok0.mean():.3f} stabilized; band of {args.band} ({time.perf_counter() - t0:.0f} s)",
          file=sys.stderr)

    def total(theta):
        itse, aux = objective(theta, problem, param)
        area, _ = region_term(build_controller(theta, param, problem.base, problem.Q, problem.R), varied, band, mcfg)
        return itse + args.w_region * (1.0 - area), (itse, area, aux.status)

    vg = jax.jit(jax.value_and_grad(total, has_aux=True))
    opt = make_optimizer(cfg)
    theta = to_unconstrained(cfg.start_values(), param)
    state = opt.init(theta)
    history, best = [], None
    for step in range(args.steps + 1):
        ts = time.perf_counter()
        (value, (itse, area, status)), grad = vg(theta)
        rec = {"step": step, "objective": float(value), "itse_loss": float(itse), "surrogate_area": float(area),
               "failed": int(np.sum(np.asarray(status) != STABILIZED)), "seconds": round(time.perf_counter() - ts, 2)}
        history.append(rec)
        print(json.dumps(rec), file=sys.stderr)
        if best is None or rec["objective"] < best[0]:
            best = (rec["objective"], step, np.asarray(theta))
        if step == args.steps:
            break
        updates, state = opt.update(jnp.where(jnp.isfinite(grad), grad, 0.0), state, theta)
        theta = optax.apply_updates(theta, updates)
    c = build_controller(jnp.asarray(best[2]), param, problem.base, problem.Q, problem.R)
    tuned = NdoSmc.paper(K=np.asarray(c.K), p=np.asarray(c.p), c1=float(c.c1), c2=float(c.c2), gamma=float(c.gamma))

    ctrls = {"paper": start, "tuned": tuned}
    ics = map_ics(args.grid)
    status = {n: grid_status(k, ics, mcfg) for n, k in ctrls.items()}
    fractions = {n: float(np.mean(s == STABILIZED)) for n, s in status.items()}
    coarse_mine = float(np.mean(ok0))
    cli = cli_fraction(COARSE)
    records = {n: evaluate_controller(k, heldout, cfg.sim_config(), cfg.weights) for n, k in ctrls.items()}
    held = summarize(records)
    doc = {**tuned_gains(tuned, cfg, param),
           "config": {**cfg.as_dict(), "command": "python -m experiments.tune_region " + " ".join(argv if argv is not None else sys.argv[1:]),
                      "W_REGION": args.w_region, "band": args.band, "map_grid": args.grid, "map_t_final": 10.0,
                      "map_axes": ["phi2", "phi2dot"]},
           "history": history, "best_step": best[1],
           "map_fraction": fractions, "coarse_check": {"grid": COARSE, "paper_fraction_here": coarse_mine, "furuta_jax_map": cli},
           "heldout": {"cases": heldout, "summary": held, "per_case": records},
           "status_grid": {n: np.asarray(s).tolist() for n, s in status.items()},
           "wall_s": round(time.perf_counter() - t0, 1)}
    (RESULTS / "tune_region_umax2_tuned.json").write_text(json.dumps(doc, indent=1) + "\n")
    plot(ics, status, fractions, args.grid, ROOT / "docs" / "img" / "tune_region_maps.png")
    (RESULTS / "tune_region_umax2_summary.md").write_text(summary_md(doc))
    print(summary_md(doc), file=sys.stderr)
    return 0


def summary_md(doc) -> str:
    h, f = doc["heldout"]["summary"], doc["map_fraction"]
    return (f"# Region as a target at u_max = {U_MAX:g} N m\n\n"
            f"Stabilized fraction of the {doc['config']['map_grid']} x {doc['config']['map_grid']} (phi2, phi2dot) map "
            f"(10 s): paper {100 * f['paper']:.1f} %, tuned {100 * f['tuned']:.1f} %.\n"
            f"Held-out ({h['n']} cases, 20 s, u_max {U_MAX:g} N m): stabilized paper {h['paper']['stabilized']}, "
            f"tuned {h['tuned']['stabilized']}; mean ITSE phi1 over the {h['common']} both stabilize: paper "
            f"{h['paper']['mean_itse_phi1']:.4g}, tuned {h['tuned']['mean_itse_phi1']:.4g} rad^2 s^2.\n"
            f"Coarse-grid check ({doc['coarse_check']['grid']} x {doc['coarse_check']['grid']}): this script "
            f"{doc['coarse_check']['paper_fraction_here']:.4f}, furuta-jax map --u-max 2: "
            f"{doc['coarse_check']['furuta_jax_map']:.4f} (paper's gains).\n"
            f"Best step {doc['best_step']} of {len(doc['history']) - 1}; surrogate area "
            f"{doc['history'][0]['surrogate_area']:.3f} -> {doc['history'][doc['best_step']]['surrogate_area']:.3f}.\n")


def plot(ics, status, fractions, grid, path) -> None:
    from furuta_jax.output.figure import subplots
    from furuta_jax.sim.simulation import STABILIZED

    fig, axes = subplots(1, len(status), figsize=(5 * len(status), 4.2), squeeze=False)
    for ax, (name, s) in zip(axes[0], status.items()):
        ok = (np.asarray(s) == STABILIZED).reshape(grid, grid)
        ax.pcolormesh(ics[:, 2].reshape(grid, grid), ics[:, 3].reshape(grid, grid), ok, cmap="Greens", vmin=0, vmax=1.4,
                      shading="nearest")
        ax.set_title(f"{name}: {100 * fractions[name]:.1f} % stabilized (u_max = {U_MAX:g} N m)")
        ax.set_xlabel("phi2(0) (rad)")
        ax.set_ylabel("phi2dot(0) (rad/s)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    sys.exit(main())

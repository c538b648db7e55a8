"""Experiment: what each controller needs from the actuator (torque limit, stabilized map fraction).

    .venv/bin/python -m experiments.torque_budget [--grid 128]

For NDO-SMC, coupled SMC and LQR (the paper's designs, varied plant, disturbances on, the
fast solver, float64):

1. the least torque limit u_max (N m) under which IC-(1) and IC-(2) are stabilized over 20 s,
   by a batched bisection: every round simulates 16 candidate limits in one vmapped call
   and keeps the bracket between the largest failing and the smallest stabilizing one;
   the limits below the reported one are checked to fail (else "not monotone" is reported);
2. the stabilized fraction of the default (phi1, phi2) map (10 s horizon, a GRID x GRID
   grid) against u_max, one vmapped call per controller over limits x grid points.

Writes experiments/results/torque_budget.json and docs/img/torque_budget.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import furuta_jax as fj  # noqa: E402
from furuta_jax.output.figure import save_figure, subplots, symbol  # noqa: E402
from furuta_jax.output.io import write_json  # noqa: E402
from furuta_jax.maps import MapSpec  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
LIMITS = (0.25, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 8.0, 12.0, math.inf)
"""Torque limits (N m) of the map fractions; inf: unlimited."""
CONTROLLERS = fj.controllers.registry.BUILTIN_CONTROLLERS


def _statuses(controller, plant, z0, config, u_max):
    """Status codes (L, N) for limits u_max (L,) and initial states z0 (N, 4), one compiled call."""

    def one(u, z):
        cfg = dataclasses.replace(config, actuator=dataclasses.replace(config.actuator, u_max=u))
        return fj.rollout(controller, plant, z, cfg).status

    run = jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None)))
    return np.asarray(run(jnp.asarray(u_max, float), jnp.asarray(z0, float)))


def least_limit(controller, plant, z0, config, lo=0.02, hi=50.0, rounds=4, k=16):
    """Least u_max in [lo, hi] (N m) that stabilizes z0 (4,), to a relative bracket of
    (hi/lo)^(1/k^rounds); None if even hi fails. Returns (value, monotone)."""
    ok_hi = _statuses(controller, plant, z0[None], config, [hi])[0, 0] == fj.status.STABILIZED
    if not ok_hi:
        return None, True
    monotone = True
    for _ in range(rounds):
        grid = np.geomspace(lo, hi, k)
        ok = _statuses(controller, plant, z0[None], config, grid)[:, 0] == fj.status.STABILIZED
        first = int(np.argmax(ok)) if ok.any() else k - 1
        monotone &= bool(np.all(ok[first:]))
        lo, hi = (grid[first - 1], grid[first]) if first > 0 else (grid[0] / 2, grid[0])
    return float(hi), monotone


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=128, help="map points per axis (default: 128, the default map)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    plant = fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)
    config = fj.SimConfig.fast(t_final=20.0)
    spec = MapSpec(grid=args.grid).validate()
    ics = spec.initial_conditions()

    def map_config(name):  # each controller at its own step of the step-size rule (furuta_jax.sim.stepsize)
        return dataclasses.replace(MapSpec(grid=args.grid, controller=name).validate().sim_config(), actuator=fj.Actuator())

    out = {"config": {"plant": "paper varied", "solver": "lawson_rk4", "dt": config.dt, "t_final_ic": 20.0,
                      "t_final_map": spec.t_final, "dt_map": {name: float(map_config(name).dt) for name in CONTROLLERS}, "grid": args.grid, "limits_N_m": [None if math.isinf(u) else u for u in LIMITS]},
           "least_u_max": {}, "map_fraction": {}}
    for name in CONTROLLERS:
        controller = fj.make_controller(name)
        out["least_u_max"][name] = {}
        for ic in ("IC1", "IC2"):
            value, monotone = least_limit(controller, plant, fj.paper.INITIAL_CONDITIONS[ic], config)
            out["least_u_max"][name][ic] = {"u_max": value, "monotone": monotone}
            print(f"{name} {ic}: least u_max {value} N m (monotone on the grid: {monotone})", file=sys.stderr)
        codes = _statuses(controller, plant, ics, map_config(name), LIMITS)
        out["map_fraction"][name] = [float(np.mean(c == fj.status.STABILIZED)) for c in codes]
        print(f"{name}: stabilized fraction {out['map_fraction'][name]}", file=sys.stderr)
    out["wall_s"] = time.perf_counter() - start
    write_json(ROOT / "experiments" / "results" / "torque_budget.json", out)

    fig, ax = subplots(figsize=(6.4, 4.2))
    shown = [u if math.isfinite(u) else 2 * LIMITS[-2] for u in LIMITS]
    for name in CONTROLLERS:
        ax.plot(shown, [100 * f for f in out["map_fraction"][name]], marker="o", label=fj.controllers.registry.controller_label(name))
    ax.set_xscale("log")
    ax.set_xticks(shown, [f"{u:g}" for u in LIMITS[:-1]] + ["none"])
    ax.set_xlabel(r"torque limit $u_{\max}$ (N m)")
    ax.set_ylabel(f"stabilized initial states (%), {args.grid} x {args.grid} "
                  f"({symbol('phi1', '(0)')}, {symbol('phi2', '(0)')}) grid")
    ax.set_title("Stabilized fraction of the default map against the torque limit (10 s)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, ROOT / "docs" / "img" / "torque_budget.png", dpi=110)
    print(f"wrote experiments/results/torque_budget.json and docs/img/torque_budget.png in {out['wall_s']:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

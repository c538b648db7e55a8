"""Experiment: how large a step the coupled SMC's map labels allow (the reason for ``CoupledSmc.auto_dt_cap``).

    .venv/bin/python -m experiments.coupled_smc_step [--grid 24]

The step-size rule (:mod:`furuta_jax.sim.stepsize`) sizes the step by stability at the upright state,
which gives the coupled SMC 1e-2 s; its sgn() switching needs a smaller one. On a GRID x GRID
default (phi1, phi2) map (varied plant, disturbances on, 10 s), the labels with Lawson RK4 at
1e-2 s and 1e-3 s are compared with RK4 at 1e-4 s. Writes experiments/results/coupled_smc_step.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import furuta_jax as fj  # noqa: E402
from furuta_jax.output.io import write_json  # noqa: E402
from furuta_jax.maps import MapSpec  # noqa: E402
from furuta_jax.sim.simulation import STABILIZED  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
STEPS = ((1e-2, "lawson_rk4"), (1e-3, "lawson_rk4"), (1e-4, "rk4"))
"""(dt in s, solver); the last is the reference."""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=24, help="map points per axis (default: 24)")
    args = parser.parse_args(argv)
    spec = MapSpec(grid=args.grid, controller="coupled_smc").validate()
    controller, plant, z0 = spec.build_controller("coupled_smc"), spec.plant(), spec.initial_conditions()
    status = {}
    for dt, solver in STEPS:
        config = fj.SimConfig(t_final=spec.t_final, dt=dt, solver=solver)
        status[(dt, solver)] = np.asarray(fj.simulate_batch(controller, plant, z0, config).status)
    reference = status[STEPS[-1]]
    rows = [{"dt": dt, "solver": solver, "stabilized_fraction": float(np.mean(s == STABILIZED)),
             "labels_equal_to_reference": float(np.mean(s == reference))} for (dt, solver), s in status.items()]
    for r in rows:
        print(f"{r['solver']} dt = {r['dt']:g} s: stabilized {100 * r['stabilized_fraction']:.1f} %, "
              f"labels equal to RK4 at 1e-4 s {100 * r['labels_equal_to_reference']:.1f} %", file=sys.stderr)
    write_json(ROOT / "experiments" / "results" / "coupled_smc_step.json",
               {"config": {"grid": args.grid, "t_final": spec.t_final, "plant": "paper varied"}, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Experiment: what gear backlash does to IC-(1) (NDO-SMC, the paper's varied plant, disturbances on, 20 s).

    python -m experiments.backlash [--no-reference]

Runs IC-(1) = [1.1, 0, 0.5, 0] without backlash and with a dead band of b = 0.5 mrad and
2 mrad (:class:`furuta_jax.Backlash`, default motor-side inertia and contact, as
``--backlash B``), with Lawson RK4 at dt = 1e-3 s (the CLI's default solver) and, unless
``--no-reference``, RK4 at the reference dt = 5e-5 s. Per run: status, phi1 and phi2 ITSE,
max |u| (the applied torque), the chattering, and how long the gear spends in the gap.
Writes experiments/results/backlash.json (docs/rig.md quotes it).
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

ROOT = Path(__file__).resolve().parent.parent
WIDTHS = (0.0, 5e-4, 2e-3)
"""Dead-band widths b (rad); 0: no backlash (no gear at all, the rigid arm)."""
SOLVERS = (("lawson_rk4", 1e-3), ("rk4", 5e-5))
T_FINAL = 20.0
SAVE_DT = 1e-2  # s between recorded samples (for the time in the gap)


def run(width: float, solver: str, dt: float) -> dict:
    controller = fj.NdoSmc.paper()
    plant = fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)
    gear = fj.Backlash(width=width) if width else None
    config = fj.SimConfig(t_final=T_FINAL, solver=solver, dt=dt, save_every=int(round(SAVE_DT / dt)), backlash=gear)
    res = fj.simulate(controller, plant, fj.paper.IC1, config)
    row = {"backlash_rad": width, "solver": solver, "dt": dt, "status": res.status_names(),
           "phi1_ITSE": float(res.metric("phi1", "ITSE")), "phi2_ITSE": float(res.metric("phi2", "ITSE")),
           "max_abs_u": float(res.max_abs_u), "chattering": float(res.chattering)}
    if gear is not None:
        delta = np.asarray(res.trajectory.rig[:, 0])
        in_gap = np.asarray(gear.penetration(delta)) == 0
        late = np.asarray(res.trajectory.t) >= 10.0
        J_m, k, c = (float(v) for v in gear.constants(plant))
        row.update(gap_fraction=float(np.mean(in_gap)), gap_fraction_last_10s=float(np.mean(in_gap[late])),
                   max_abs_play_rad=float(np.max(np.abs(delta))), J_m=J_m, k=k, c=c)
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-reference", action="store_true", help="skip the RK4 reference runs (dt = 5e-5 s)")
    args = parser.parse_args(argv)
    rows = []
    for solver, dt in SOLVERS[:1] if args.no_reference else SOLVERS:
        base = None
        for width in WIDTHS:
            row = run(width, solver, dt)
            base = base or row
            for key in ("phi1_ITSE", "phi2_ITSE", "max_abs_u"):
                row[f"{key}_vs_none"] = row[key] / base[key] - 1.0
            rows.append(row)
            print(f"{solver} dt {dt:g}: b = {1e3 * width:g} mrad: {row['status']}, ITSE phi1 {row['phi1_ITSE']:.5g} "
                  f"({100 * row['phi1_ITSE_vs_none']:+.2f} %), phi2 {row['phi2_ITSE']:.5g} "
                  f"({100 * row['phi2_ITSE_vs_none']:+.2f} %), max|u| {row['max_abs_u']:.4g} N m "
                  f"({100 * row['max_abs_u_vs_none']:+.2f} %)", file=sys.stderr)
    write_json(ROOT / "experiments" / "results" / "backlash.json",
               {"config": {"ic": list(fj.paper.IC1), "controller": "ndo_smc (printed gains)", "plant": "paper varied",
                           "disturbance": "paper sinusoids", "t_final": T_FINAL,
                           "backlash": {"inertia_share": float(fj.Backlash().inertia_share),
                                        "frequency": float(fj.Backlash().frequency),
                                        "damping_ratio": float(fj.Backlash().damping_ratio)}},
                "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())

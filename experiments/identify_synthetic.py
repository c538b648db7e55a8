"""Experiment: how well `identify` recovers a hidden plant and friction, and how long a fit takes.

    python -m experiments.identify_synthetic [--t-final S]

A hidden plant (not a preset's) with viscous and Coulomb friction at both joints is excited by two
`excite`-style multisine plans (different bands) from rest, hanging, simulated at 1 kHz and read
through a 4096-count encoder with one count of Gaussian noise. `identify` fits both runs together;
a third plan (another band) is held out and predicted from its first segment's fitted state. Records
per quantity the fitted value, its standard error and the error against the hidden value, the
normalised RMS errors, and the wall time of the fit with the load average. Writes
experiments/results/identify_synthetic.json (docs/guide/bench.md quotes it).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from furuta_jax.identify import Run, combinations, fit, predict  # noqa: E402
from furuta_jax.identify.excite import plan_excitation, quantise  # noqa: E402
from furuta_jax.identify.model import KAPPA  # noqa: E402
from furuta_jax.model.params import FurutaParams  # noqa: E402
from furuta_jax.output.io import write_json  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
HIDDEN = FurutaParams(m2=0.027, l1=0.09, l2=0.07, J1=2.6e-4, J2=4.0e-5)
FRICTION = (8e-4, 1.5e-3, 4e-5, 2e-5)
BANDS = ((0.4, 6.0), (0.6, 8.0), (0.5, 7.0))  # Hz: two training runs, one held out
COUNTS = 4096


def runs(t_final: float) -> list[Run]:
    rng = np.random.default_rng(0)
    out = []
    for i, (lo, hi) in enumerate(BANDS):
        plan = plan_excitation(HIDDEN, FRICTION, u_max=0.05, phi1_max=1.5, t_final=t_final, f_min=lo, f_max=hi)
        q = [quantise(plan.states[:, j], COUNTS, 2 * math.pi / COUNTS, rng) for j in (0, 2)]
        out.append(Run(f"plan{i + 1}.csv", plan.t, plan.u, q[0], q[1], None, 0.0))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=5.0, help="length of each run in seconds (default: 5)")
    args = ap.parse_args(argv)
    train_a, train_b, held = runs(args.t_final)
    load0 = os.getloadavg()
    start = time.perf_counter()
    result = fit([train_a, train_b], segment=0.5, starts=4)
    seconds = time.perf_counter() - start
    start = time.perf_counter()
    result_warm = fit([train_a, train_b], segment=0.5, starts=4)
    warm = time.perf_counter() - start
    _, held_nrms = predict(result, held)
    true = dict(zip(KAPPA, [*map(float, combinations(HIDDEN)), *FRICTION]))
    rows = {n: {"hidden": true[n], "fitted": result.kappa[n], "standard_error": result.se[n],
                "error_percent": 100 * (result.kappa[n] / true[n] - 1)} for n in KAPPA}
    fields = {n: {"hidden": float(getattr(HIDDEN, n)), "fitted": result.params[n], "standard_error": result.params_se[n],
                  "error_percent": 100 * (result.params[n] / float(getattr(HIDDEN, n)) - 1)} for n in ("m2", "l1", "l2", "J1", "J2")}
    out = {"config": {"t_final_per_run": args.t_final, "sample_period": 1e-3, "encoder_counts": COUNTS,
                      "noise_std_counts": 1, "segment": 0.5, "starts": 4, "bands_hz": BANDS,
                      "hidden": HIDDEN.as_dict(), "friction": dict(zip(KAPPA[5:], FRICTION))},
           "combinations_and_friction": rows, "fields": fields, "d_from_data": result.d_from_data,
           "separation": result.separation, "nrms_segments": result.nrms, "nrms_held_out_free_run": held_nrms,
           "fit_seconds_first": seconds, "fit_seconds_warm": warm, "lm_steps": result_warm.steps,
           "load_average_before": load0, "load_average_after": os.getloadavg()}
    path = write_json(ROOT / "experiments" / "results" / "identify_synthetic.json", out)
    for n, r in rows.items():
        print(f"{n:>7}: {r['fitted']:.5g} +- {r['standard_error']:.2g} (hidden {r['hidden']:.5g}, {r['error_percent']:+.2f} %)")
    print(f"held out: normalised RMS error phi1 {held_nrms[0]:.2%}, phi2 {held_nrms[1]:.2%}; fit {seconds:.1f} s "
          f"(warm {warm:.1f} s), load {load0[0]:.1f}; wrote {path}")


if __name__ == "__main__":
    main()

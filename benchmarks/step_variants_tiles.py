"""The fused step by batch size, with and without tiles, with libm's log and the vectorised one: ns of CPU
per trajectory-step at N = 128 .. 4096, in one process pinned to one core.

    python -m benchmarks.step_variants_tiles            # stores the rows in results_scale.json ("step_tiles")
    python -m benchmarks.step_variants_tiles --no-write --reps 3

The fused route (straight stages, multi-output fusion: what ``simulate_batch`` and the maps take for a
large batch), the NDO-SMC of the paper on its varied plant, Lawson RK4 at 1e-3 s, about 2e5
trajectory-steps a call at every size (N x steps constant). Forms: *tiled* (the default: the lanes in
tiles of :data:`furuta_jax.sim.tiles.TILE_LANES`) against *whole* (the batch as one tile), both with the
vectorised log (:func:`furuta_jax._internal.linalg.log`, the default); at N = 1024 also both with
``jnp.log`` (libm's, called per element: the step before). The forms' programs are compiled side by side
and called in turns, least of the repetitions; each form's N = 1024 results are compared with the
*whole, libm log* ones (the step before).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time

SIZES = (128, 256, 512, 1024, 2048, 4096)
WORK = 200 * 1024
"""Trajectory-steps of one call at every size."""
FORMS = {"tiled": (True, "vector"), "whole": (False, "vector"), "tiled, libm log": (True, "libm"),
         "whole, libm log": (False, "libm")}
REFERENCE = "whole, libm log"


def _compile(n: int, form: str, steps: int):
    import jax.numpy as jnp

    import furuta_jax as fj
    from benchmarks import workload as W
    from furuta_jax._internal import linalg
    from furuta_jax.sim import fusion, tiles

    tiled, log = FORMS[form]
    ctrl, plant = W.paper_setup()
    cfg = fusion.straight(W.config(steps * W.FAST_DT))
    z = jnp.asarray(W.throughput_ics(n))
    saved = tiles.TILE_LANES, linalg.log
    tiles.TILE_LANES = tiles.TILE_LANES if tiled else 1 << 30  # read while tracing
    linalg.log = linalg.log if log == "vector" else jnp.log
    try:
        fn = fusion.fused_jit(lambda zz: fj.rollout_batch(ctrl, plant, zz, cfg))  # a new function: its own program
        t0 = time.perf_counter()
        compiled = fn.lower(z).compile()
        return compiled, z, time.perf_counter() - t0
    finally:
        tiles.TILE_LANES, linalg.log = saved


def measure(reps: int) -> dict:
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    from furuta_jax.sim import tiles

    out = {"reps": reps, "work": WORK, "tile_lanes": tiles.TILE_LANES, "load": list(os.getloadavg()), "sizes": {}}
    for n in SIZES:
        steps = WORK // n
        forms = list(FORMS) if n == 1024 else ["tiled", "whole"]
        progs = {f: _compile(n, f, steps) for f in forms}
        results = {f: c(z) for f, (c, z, _) in progs.items()}
        times = {f: [] for f in forms}
        for _ in range(reps):
            for f, (c, z, _) in progs.items():
                p = time.process_time()
                jax.block_until_ready(c(z))
                times[f].append(time.process_time() - p)
        row = {"steps": steps, "tiles": list(tiles.tiling(n)),
               "forms": {f: {"cpu_ns": min(times[f]) / (n * steps) * 1e9, "compile_s": progs[f][2]} for f in forms}}
        ref = results[REFERENCE if REFERENCE in results else "whole"]
        for f, r in results.items():
            m, m0 = np.asarray(r.metrics), np.asarray(ref.metrics)
            row["forms"][f]["bit_equal"] = bool(np.array_equal(m, m0) and np.array_equal(np.asarray(r.final_z), np.asarray(ref.final_z)))
            row["forms"][f]["max_rel_diff_metrics"] = float(np.max(np.abs(m - m0) / np.maximum(np.abs(m0), 1e-300)))
            row["forms"][f]["status_equal"] = bool(np.array_equal(np.asarray(r.status), np.asarray(ref.status)))
        out["sizes"][str(n)] = row
        print(n, {f: round(v["cpu_ns"], 1) for f, v in row["forms"].items()}, flush=True)
    out["load_end"] = list(os.getloadavg())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--no-write", action="store_true")
    opts = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity") and shutil.which("taskset"):
        os.sched_setaffinity(0, {0})  # one core, as benchmarks.step_variants runs (before JAX starts its threads)
    out = measure(opts.reps)
    print(json.dumps(out, indent=1))
    if not opts.no_write:
        from benchmarks.report import store_scale

        store_scale("step_tiles", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Variants of the batched step, side by side in one process: ns per trajectory-step (wall and CPU).

    python -m benchmarks.step_variants            # N = 1024, 200 steps; prints JSON, stores it in results_scale.json
    python -m benchmarks.step_variants --n 8 --steps 100 --no-write

*loop*: the solvers' four stages as the iterations of a small loop (the code as it is); *unrolled*:
the same stages written out (straight-line code). Both compiled first, then called in turns
(interleaved repetitions, the least time of each kept), with the XLA:CPU small-loop option of
the ``furuta-jax`` command. The metrics of both are compared (equal to rounding).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from furuta_jax.cli.xla_setup import enable_fast_loops

enable_fast_loops()  # before JAX starts: the loops compiled as the furuta-jax command compiles them


def _unrolled(rhs, x, n_dynamic, update):
    import jax.numpy as jnp

    from furuta_jax._internal.batching import filled_like

    zero = filled_like(x[0], 0.0, x[0].dtype)
    y, acc, u0, m = x[:n_dynamic], tuple(zero for _ in x), zero, filled_like(x[0], jnp.inf, x[0].dtype)
    for s in range(4):
        k, u, ms = rhs(s, y)
        acc, y = update(s, k, acc)
        u0 = u if s == 0 else u0
        m = jnp.minimum(m, ms)
    return acc, u0, m


def measure(n: int, steps: int, reps: int) -> dict:
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import furuta_jax as fj
    from benchmarks import workload as W
    from furuta_jax.solvers import lawson

    ctrl, plant = W.paper_setup()
    cfg = W.config(steps * W.FAST_DT)
    z = jnp.asarray(W.throughput_ics(n))
    compiled, original = {}, lawson._stage_loop
    try:
        for name, loop in (("loop", original), ("unrolled", _unrolled)):
            lawson._stage_loop = loop
            compiled[name] = jax.jit(lambda zz: fj.rollout_batch(ctrl, plant, zz, cfg)).lower(z).compile()
    finally:
        lawson._stage_loop = original
    a, b = compiled["loop"](z), compiled["unrolled"](z)
    diff = float(jnp.max(jnp.abs(a.metrics - b.metrics) / jnp.maximum(jnp.abs(a.metrics), 1e-300)))
    times = {k: [] for k in compiled}
    for _ in range(reps):
        for k, c in compiled.items():
            w, p = time.perf_counter(), time.process_time()
            jax.block_until_ready(c(z))
            times[k].append((time.perf_counter() - w, time.process_time() - p))
    per = lambda s: s / (n * steps) * 1e9  # noqa: E731
    return {"n": n, "steps": steps, "reps": reps, "max_rel_diff_metrics": diff,
            "status_equal": bool(jnp.all(a.status == b.status)), "load": list(os.getloadavg()),
            "variants": {k: {"wall_ns": per(min(t for t, _ in v)), "cpu_ns": per(min(c for _, c in v))}
                         for k, v in times.items()}}


def c_step(n: int, steps: int, reps: int) -> dict:
    """ns per trajectory-step of the C program's Lawson RK4 loop (no early stop), one thread, scalar and SIMD."""
    from benchmarks import c_ref, numpy_ref
    from benchmarks import workload as W

    ctrl, plant = W.paper_setup()
    c = numpy_ref.constants(ctrl, plant, W.config(steps * W.FAST_DT))
    z0 = W.throughput_ics(n)
    out = {}
    for simd in (False, True):
        runs = [c_ref.run(c, z0, 1.0, W.FAST_DT, steps, early_exit=False, solver="lawson_rk4", threads=1, simd=simd)
                for _ in range(reps)]
        out["simd" if simd else "scalar"] = min(r.compute_s for r in runs) / (n * steps) * 1e9
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--no-write", action="store_true")
    opts = ap.parse_args(argv)
    out = measure(opts.n, opts.steps, opts.reps)
    out["c_ns"] = c_step(opts.n, 10 * opts.steps, opts.reps)  # the same step in C, right after
    print(json.dumps(out, indent=1))
    if not opts.no_write:
        from benchmarks.report import SCALE_RESULTS, write

        data = json.loads(SCALE_RESULTS.read_text()) if SCALE_RESULTS.exists() else {}
        data.setdefault("step", {})[str(opts.n)] = out
        SCALE_RESULTS.write_text(json.dumps(data, indent=1) + "\n")
        write()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The closed-loop step by route, side by side: ns per trajectory-step (wall and CPU) at N = 1, 8, 64, 256
and 1024, the batch-of-8 ratio, and the C program's Lawson step in the same run.

    python -m benchmarks.step_variants            # stores the rows in results_scale.json, renders BENCHMARKS.md
    python -m benchmarks.step_variants --steps 50 --reps 2 --no-write

XLA reads its process options once, so each setting runs in its own process, one after the other,
pinned to one core (``taskset -c 0`` where there is one):

- *before, from Python*: ``import furuta_jax`` before it turned the XLA:CPU loop options on
  (``FURUTA_JAX_FAST_LOOPS=0``: no options), the stages as the loop;
- *default, from Python*: a plain ``import furuta_jax`` (the harness sets no flags: the package adds
  the fast-loop options itself), with two forms compiled side by side: *loop* (the stages as a loop,
  the program of a differentiated or small batch) and *fused* (compiled with multi-output fusion, the
  stages as straight-line code: what ``simulate_batch`` and the maps pick for a large batch,
  :func:`furuta_jax._internal.xla_options.fusion_pays`);
- *default, command*: the same after the ``furuta-jax`` command's process set-up (``map``), without its
  compilation cache (so compile times are comparable);
- *fusion for the process*: ``FURUTA_JAX_FUSION=1`` (multi-output fusion for every program, the
  earlier opt-in), the stages as straight-line code.

In each process: one trajectory (``rollout``, the single-trajectory program), batches of 8 .. 1024
(``rollout_batch``), least time of the repetitions, and each program's compile time; the batch-of-8
target's harness (``simulate()`` of one 20 s trajectory against ``simulate_batch`` of 8); the metrics
of the N = 1024 batch, compared across every form and setting (relative difference).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = {
    "before, from Python": {"env": {"FURUTA_JAX_FAST_LOOPS": "0"}, "forms": ["loop"]},
    "default, from Python": {"env": {}, "forms": ["loop", "fused"]},
    "default, command": {"env": {}, "forms": ["loop", "fused"], "command": True},
    "fusion for the process": {"env": {"FURUTA_JAX_FUSION": "1"}, "forms": ["straight"]},
}
SIZES = (1, 8, 64, 256, 1024)
STEP_FACTOR = {1: 10, 8: 10, 64: 4, 256: 1, 1024: 1}
"""Steps of each size's run, in multiples of ``--steps``."""
REFERENCE = "before, from Python"
"""The setting whose N = 1024 metrics the others are compared with."""


def _least(fns: dict, reps: int) -> dict:
    """{name: (least wall s, least CPU s)} of the calls, in turns."""
    times = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            w, p = time.perf_counter(), time.process_time()
            fn()
            times[k].append((time.perf_counter() - w, time.process_time() - p))
    return {k: (min(t for t, _ in v), min(c for _, c in v)) for k, v in times.items()}


def child(setting: str, steps: int, reps: int) -> dict:
    """The measurements of one setting, in this process (started with its environment)."""
    if SETTINGS[setting].get("command"):
        from furuta_jax.cli.main import _configure_process

        _configure_process("map")
    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    import furuta_jax as fj
    from benchmarks import workload as W
    from furuta_jax._internal import xla_options
    from furuta_jax.sim import fusion

    ctrl, plant = W.paper_setup()
    out = {"setting": setting, "xla_flags": os.environ.get("XLA_FLAGS", ""), "load": list(os.getloadavg()), "sizes": {}}
    forms = SETTINGS[setting]["forms"]
    for n in SIZES:
        n_steps = steps * STEP_FACTOR[n]
        cfg = W.config(n_steps * W.FAST_DT)
        z = jnp.asarray(W.throughput_ics(n)[0] if n == 1 else W.throughput_ics(n))
        compiled, compile_s = {}, {}
        for form in (["loop"] if n == 1 else forms):  # one trajectory: the rollout program (never fused)
            c = fusion.straight(cfg) if form in ("fused", "straight") else cfg
            run = (lambda zz, c=c: fj.rollout(ctrl, plant, zz, c)) if n == 1 else (lambda zz, c=c: fj.rollout_batch(ctrl, plant, zz, c))
            jit = fusion.fused_jit(run) if form == "fused" else jax.jit(run)
            t0 = time.perf_counter()
            compiled[form] = jit.lower(z).compile()
            compile_s[form] = time.perf_counter() - t0
        results = {k: c(z) for k, c in compiled.items()}
        best = _least({k: (lambda c=c: jax.block_until_ready(c(z))) for k, c in compiled.items()}, reps)
        per = lambda s: s / (n * n_steps) * 1e9  # noqa: E731
        row = {"steps": n_steps, "auto_fused": bool(n > 1 and xla_options.fusion_pays(n, round(W.TABLE_T / W.FAST_DT))),
               "forms": {k: {"wall_ns": per(w), "cpu_ns": per(p), "compile_s": compile_s[k]} for k, (w, p) in best.items()}}
        if n == 1024:
            row["status"] = {k: np.asarray(r.status).tolist() for k, r in results.items()}
            row["metrics"] = {k: np.asarray(r.metrics).ravel().tolist() for k, r in results.items()}
        out["sizes"][str(n)] = row
    # The batch-of-8 target's harness: simulate() of one 20 s trajectory against simulate_batch of 8
    # (in the form simulate_batch picks).
    cfg20 = W.config(W.TABLE_T)
    z1, z8 = jnp.asarray(fj.paper.IC1), jnp.asarray(W.tuning_ics(8))
    one = lambda: fj.simulate(ctrl, plant, z1, cfg20).status.block_until_ready()  # noqa: E731
    eight = lambda: fj.simulate_batch(ctrl, plant, z8, cfg20).status.block_until_ready()  # noqa: E731
    one(), eight()
    best = _least({"simulate": one, "simulate_batch_8": eight}, reps)
    out["batch8"] = {k: {"wall_s": w, "cpu_s": p} for k, (w, p) in best.items()}
    out["batch8"]["ratio_wall"] = best["simulate_batch_8"][0] / best["simulate"][0]
    out["batch8"]["ratio_cpu"] = best["simulate_batch_8"][1] / best["simulate"][1]
    out["load_end"] = list(os.getloadavg())
    return out


def _run_child(setting: str, steps: int, reps: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "FURUTA_JAX_FAST_LOOPS", "FURUTA_JAX_FUSION")}
    env.update(SETTINGS[setting]["env"], PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               FURUTA_JAX_CACHE_DIR="")  # no persistent compilation cache: compile times comparable
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    cmd = [*pin, sys.executable, "-m", "benchmarks.step_variants", "--child", setting, "--steps", str(steps), "--reps", str(reps)]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{setting}: exit {proc.returncode}\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT "):])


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
    out["note"] = f"C loop wall time (its own clock), 1 thread, N = {n}, {steps} steps, pinned like the JAX runs"
    return out


def _differences(runs: dict) -> dict:
    """Largest relative difference of the N = 1024 metrics of every form and setting from :data:`REFERENCE`'s loop,
    and whether every status is equal."""
    import numpy as np

    ref = runs[REFERENCE]["sizes"]["1024"]
    m0, s0 = np.asarray(ref["metrics"]["loop"]), ref["status"]["loop"]
    out = {}
    for setting, r in runs.items():
        row = r["sizes"]["1024"]
        for form, m in row["metrics"].items():
            m = np.asarray(m)
            rel = float(np.max(np.abs(m - m0) / np.maximum(np.abs(m0), 1e-300)))
            out[f"{setting} / {form}"] = {"max_rel_diff_metrics": rel, "status_equal": row["status"][form] == s0}
    return out


def measure(steps: int, reps: int) -> dict:
    runs = {s: _run_child(s, steps, reps) for s in SETTINGS}
    out = {"steps": steps, "reps": reps, "runs": runs, "vs_before": _differences(runs)}
    for r in runs.values():  # the metrics were only for the comparison
        for key in ("metrics", "status"):
            r["sizes"]["1024"].pop(key, None)
    pin = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if pin is not None and shutil.which("taskset"):
        os.sched_setaffinity(0, {0})  # the C program on the same core as the JAX runs
    try:
        out["c_ns"] = c_step(1024, 10 * steps, reps)
        out["c_ns_8"] = c_step(8, 10 * steps, reps)
    finally:
        if pin is not None:
            os.sched_setaffinity(0, pin)
    out["load"] = list(os.getloadavg())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200, help="steps of the N = 256 and 1024 runs (smaller N: more, STEP_FACTOR)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--child", choices=list(SETTINGS), help=argparse.SUPPRESS)
    opts = ap.parse_args(argv)
    if opts.child:
        print("RESULT " + json.dumps(child(opts.child, opts.steps, opts.reps)))
        return 0
    out = measure(opts.steps, opts.reps)
    print(json.dumps(out, indent=1))
    if not opts.no_write:
        from benchmarks.report import store_scale

        store_scale("step", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The throughput and accuracy suite: write benchmarks/results.json, then BENCHMARKS.md.

    python -m benchmarks.run            # the full suite (~10-15 min on a 2-core machine)
    python -m benchmarks.run --quick    # a smoke run with small sizes (numbers not representative)
    python -m benchmarks.run --only throughput,map --no-write

``python -m benchmarks.report`` rewrites BENCHMARKS.md from the stored results without running
anything.

Every task runs in its own process (one XLA device, or all cores as forced host devices
via XLA_FLAGS=--xla_force_host_platform_device_count), one after the other, so the
figures of one run are measured side by side on the same machine state; they are
reported as medians with min and max, and compared as ratios.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import report
from benchmarks.runner import cpu_name, finish, run_task

BASELINE_COMMIT = "7090c072595f4664e7f9c4b4bd037a8efdb1f654"
"""The simulator before the hot-loop changes (flat state, RK4 and Lawson RK4 as in SimConfig.fast)."""


def plan(quick: bool, n_cores: int, work: str):
    sizes = [1, 64, 256] if quick else [1, 64, 1024, 8192]
    reps = 3 if quick else 5
    target = 0.05 if quick else 0.4
    grid = 32 if quick else 128
    tp = {"sizes": sizes, "reps": reps, "target_s": target, "rk4_min_n": 64 if quick else 1024}
    return [
        ("compile", 1, {}),
        ("baseline", 1, {"variant": "before", "commit": BASELINE_COMMIT, "sizes": [1, 64] if quick else [1, 64, 1024],
                         "per_step_guess": 1e-6, "target_s": target, "reps": reps}),
        ("baseline", 1, {"variant": "after", "commit": BASELINE_COMMIT, "sizes": [1, 64] if quick else [1, 64, 1024],
                         "per_step_guess": 1e-6, "target_s": target, "reps": reps}),
        ("throughput", 1, tp),
        ("throughput", n_cores, tp),
        ("references", 1, {"sizes": sizes, "numpy_sizes": [64, 256] if quick else [64, 1024, 8192], "reps": reps,
                           "target_s": target}),
        ("accuracy", 1, {"table_t": 2.0 if quick else 20.0, "check_t": 0.2}),
        ("scipy", 1, {"t_stiff": 0.5 if quick else 2.0, "t_explicit": 0.1 if quick else 0.5}),
        ("map", n_cores, {"grid": grid, "t_final": 2.0 if quick else 10.0, "ref_stride": 4, "fine_stride": 8,
                          "rounds": 2 if quick else 3, "work": work}),
        ("grad", 1, {"checkpoint": True, "chunk": 2000, "reps": 3, "cases": [[1, 2.0], [8, 2.0]] if quick else [[1, 20.0], [64, 20.0]]}),
        ("grad", 1, {"checkpoint": True, "chunk": 200, "reps": 3, "cases": [[8, 2.0]] if quick else [[64, 20.0]]}),
        ("grad", 1, {"checkpoint": False, "reps": 3, "cases": [[1, 2.0]] if quick else [[1, 20.0], [64, 1.0]]}),
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes: checks the pipeline, numbers not representative")
    ap.add_argument("--only", help="comma-separated task names (compile, baseline, throughput, references, accuracy, scipy, map, grad)")
    ap.add_argument("--no-write", action="store_true", help="print this suite's sections instead of writing results.json and BENCHMARKS.md")
    ap.add_argument("--results", type=Path, default=report.SUITE_RESULTS,
                    help="where to write the results (default: benchmarks/results.json); BENCHMARKS.md is rewritten only for the default")
    opts = ap.parse_args(argv)
    n_cores = os.cpu_count() or 1
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    only = set(opts.only.split(",")) if opts.only else None
    results = {"meta": {"quick": opts.quick, "started": time.strftime("%Y-%m-%d %H:%M:%S"), "cpu_count": n_cores,
                        "platform": platform.platform(), "python": platform.python_version(),
                        "cpu": cpu_name(), "load_average_start": list(os.getloadavg())}, "tasks": []}
    try:
        import jax

        results["meta"]["jax"] = jax.__version__
    except ImportError:
        pass
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as work:
        for name, devices, args in plan(opts.quick, n_cores, work):
            if only and name not in only:
                continue
            log(f"[{time.perf_counter() - t_start:6.0f} s] {name} (devices={devices}) ...")
            out = run_task(name, devices, args, log)
            results["tasks"].append({"task": name, "devices": devices, "args": {k: v for k, v in args.items() if k != "work"}, "result": out})
        _label_agreement(results, Path(work))
    from benchmarks.report_suite import render

    return finish(results, t_start, opts.results, render=render, no_write=opts.no_write,
                  rewrite_page=opts.results == report.SUITE_RESULTS, log=log)


def _label_agreement(results: dict, work: Path) -> None:
    """Compare the map labels of the fast settings with the references on shared sub-grids."""
    import numpy as np

    def load(name):
        p = work / f"{name}.npy"
        return np.load(p) if p.exists() else None

    fast64, fast32 = load("map_fast_float64"), load("map_fast_float32")
    fine, nb_ref, rk4_sub = load("numba_fine"), load("numba_rk4_reference"), load("map_rk4_subgrid")
    out = {}
    def agree(a, b):
        return {"points": int(a.size), "equal_fraction": float(np.mean(a.ravel() == b.ravel())), "differ": int(np.sum(a.ravel() != b.ravel()))}
    tasks = {t["task"]: t for t in results["tasks"]}
    fine_stride = tasks.get("map", {}).get("args", {}).get("fine_stride", 8)
    ref_stride = tasks.get("map", {}).get("args", {}).get("ref_stride", 4)
    if fast64 is not None:
        if fine is not None:
            out["fast_float64_vs_fine"] = agree(fast64[::fine_stride, ::fine_stride], fine)
        if nb_ref is not None:
            out["fast_float64_vs_numba_rk4_5e-5"] = agree(fast64[::ref_stride, ::ref_stride], nb_ref)
        if fast32 is not None:
            out["fast_float32_vs_fast_float64_full_map"] = agree(fast32, fast64)
    if fast32 is not None and fine is not None:
        out["fast_float32_vs_fine"] = agree(fast32[::fine_stride, ::fine_stride], fine)
    if nb_ref is not None and fine is not None:
        sub = ref_stride and fine_stride // ref_stride
        out["numba_rk4_5e-5_vs_fine"] = agree(nb_ref.reshape(int(np.sqrt(nb_ref.size)), -1)[::sub, ::sub], fine)
    if rk4_sub is not None and fine is not None:
        out["furuta_jax_rk4_5e-5_vs_fine"] = agree(rk4_sub, fine)
    results["labels"] = out


if __name__ == "__main__":
    sys.exit(main())

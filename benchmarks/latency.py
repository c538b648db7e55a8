"""The latency suite: how long a user waits, before and after side by side.

One 20 s trajectory and small batches, the default map at the step the step-size rule allows,
gradients of 64 rollouts, a small map end to end next to the C reference, the C and numba step
costs, and ``furuta-jax reproduce`` from a cold start.

    python -m benchmarks.latency                 # writes benchmarks/results_latency.json, then BENCHMARKS.md
    python -m benchmarks.latency --only single,references --no-write
    python -m benchmarks.latency --only startup,references --no-write   # the map end to end and the C step costs

"Before" is the furuta_jax of ``BEFORE_COMMIT`` (exported with ``git archive``) without the
XLA:CPU small-loop option; "after" is this checkout as the furuta-jax command runs it. Every
task runs in its own process, one after the other, so both see the same machine load.
``python -m benchmarks.report`` rewrites BENCHMARKS.md from the stored results without running
anything.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import report
from benchmarks.runner import ROOT, cpu_name, finish, run_task

BEFORE_COMMIT = "dd2e8743f3d899df8a0336b4f22b70cca5cad031"
"""main before the latency changes that BENCHMARKS.md describes."""


def export(commit: str, dest: Path) -> str:
    """``furuta_jax`` of ``commit`` under ``dest`` (for ``run_task(code=...)``)."""
    archive = subprocess.run(["git", "archive", commit, "furuta_jax"], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return str(dest)


def plan(n_cores: int, work: str):
    grid, t_map = 128, 10.0
    single = {"t_final": 20.0, "reps": 5, "big_steps": 200, "batch_sizes": [2, 4, 8, 16]}
    grad = {"checkpoint": True, "chunk": 2000, "reps": 3, "cases": [[64, 20.0]]}
    return [
        ("single", 1, single, "before"), ("single", 1, single, "after"),
        ("references", 1, {"sizes": [1, 1024], "numpy_sizes": [], "reps": 3, "target_s": 0.3}, "after"),
        ("map_dt", n_cores, {"grid": grid, "t_final": t_map, "dt": 1e-3, "label": "before", "work": work}, "before"),
        ("map_dt", n_cores, {"grid": grid, "t_final": t_map, "dt": 1e-3, "label": "after_1e-3", "work": work}, "after"),
        ("map_dt", n_cores, {"grid": grid, "t_final": t_map, "dt": None, "label": "after_auto", "work": work}, "after"),
        ("fine_labels", n_cores, {"grid": grid, "t_final": t_map, "stride": 8, "work": work}, "after"),
        ("grad", 1, grad, "before"), ("grad", 1, {**grad, "chunk": 100}, "after"),
        ("startup", 1, {"grid": 32, "reps": 3, "threads": n_cores, "sizes": [1, 1024], "steps_n1": 100_000,
                        "steps_batch": 2000, "work": work}, "after"),
        ("reproduce", 1, {"reps": 2}, "after"),
    ]


def _labels(work: Path, stride: int = 8) -> dict:
    import numpy as np

    fine = work / "fine_labels.npy"
    out = {}
    maps = {p.stem[len("map_dt_"):]: np.load(p) for p in work.glob("map_dt_*.npy")}
    if fine.exists():
        ref = np.load(fine)
        for name, st in maps.items():
            sub = st[::stride, ::stride]
            out[f"{name}_vs_rk4_1e-5"] = {"points": int(sub.size), "equal_fraction": float(np.mean(sub == ref))}
    if "before" in maps:
        for name, st in maps.items():
            out[f"{name}_vs_before_full_map"] = {"points": int(st.size), "equal_fraction": float(np.mean(st == maps["before"]))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", help="comma-separated task names (single, references, map_dt, fine_labels, grad, startup, reproduce)")
    ap.add_argument("--no-write", action="store_true", help="print this suite's section instead of writing results_latency.json and BENCHMARKS.md")
    opts = ap.parse_args(argv)
    only = set(opts.only.split(",")) if opts.only else None
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    n_cores = os.cpu_count() or 1
    results = {"meta": {"started": time.strftime("%Y-%m-%d %H:%M:%S"), "cpu": cpu_name(), "cpu_count": n_cores,
                        "before_commit": BEFORE_COMMIT, "load_average_start": list(os.getloadavg())}, "tasks": []}
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as work, tempfile.TemporaryDirectory() as old:
        before = export(BEFORE_COMMIT, Path(old))
        for name, devices, args, variant in plan(n_cores, work):
            if only and name not in only:
                continue
            log(f"[{time.perf_counter() - t_start:6.0f} s] {name} {variant} (devices={devices}) ...")
            out = run_task(name, devices, args, log, fast_loops=variant == "after", code=before if variant == "before" else None)
            results["tasks"].append({"task": name, "variant": variant, "devices": devices,
                                     "args": {k: v for k, v in args.items() if k != "work"}, "result": out})
        results["labels"] = _labels(Path(work))
    from benchmarks.report_latency import render

    return finish(results, t_start, report.LATENCY_RESULTS, render=render, no_write=opts.no_write, rewrite_page=True, log=log)


if __name__ == "__main__":
    sys.exit(main())

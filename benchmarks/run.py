"""Run the benchmark suite and write BENCHMARKS.md and benchmarks/results.json.

    python -m benchmarks.run            # the full suite (~10-15 min on a 2-core machine)
    python -m benchmarks.run --quick    # a smoke run with small sizes (numbers not representative)
    python -m benchmarks.run --only throughput,map --no-write
    python -m benchmarks.run --render-only   # rewrite BENCHMARKS.md from benchmarks/results.json

Every task runs in its own process (one XLA device, or all cores as forced host devices
via XLA_FLAGS=--xla_force_host_platform_device_count), one after the other, so the
figures of one run are measured side by side on the same machine state; they are
reported as medians with min and max, and compared as ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results.json"
REPORT = ROOT / "BENCHMARKS.md"
BASELINE_COMMIT = "7090c072595f4664e7f9c4b4bd037a8efdb1f654"
"""The simulator before the hot-loop work of issue 5 (flat state, RK4 and Lawson RK4 as in SimConfig.fast)."""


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


def run_task(name: str, devices: int, args: dict, log, *, fast_loops: bool = True, code: str | None = None) -> dict:
    """Run one task in a fresh process. ``fast_loops``: with the XLA:CPU small-loop option
    (:mod:`furuta_jax.cli.xla_setup`, as the furuta-jax command runs); ``code``: a folder whose
    ``furuta_jax`` package replaces this checkout's (an earlier commit, for before/after)."""
    env = dict(os.environ)
    flags = [f for f in env.get("XLA_FLAGS", "").split() if "xla_force_host_platform_device_count" not in f]
    if devices > 1:
        flags.append(f"--xla_force_host_platform_device_count={devices}")
    env["XLA_FLAGS"] = " ".join(flags)
    if fast_loops and env.get("FURUTA_JAX_FAST_LOOPS", "1") != "0":
        from furuta_jax.cli.xla_setup import _with_option, fast_loops_enabled

        if not fast_loops_enabled(env["XLA_FLAGS"]):
            env["XLA_FLAGS"] = _with_option(env["XLA_FLAGS"])
    elif not fast_loops:
        env["XLA_FLAGS"] = " ".join(f for f in flags if "small_while_loop" not in f)
    env["PYTHONPATH"] = os.pathsep.join([*([code] if code else []), str(ROOT), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, "-m", "benchmarks.tasks", name, json.dumps(args)]
    t0 = time.perf_counter()
    # From a neutral folder when another furuta_jax is to be imported (python -m puts the cwd first).
    proc = subprocess.run(cmd, cwd=tempfile.gettempdir() if code else ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    lines = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        log(f"  task {name} failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
        return {"error": proc.stderr[-3000:], "returncode": proc.returncode, "wall_s": wall}
    out = json.loads(lines[-1][len("RESULT "):])
    out["process_wall_s"] = wall
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes: checks the pipeline, numbers not representative")
    ap.add_argument("--only", help="comma-separated task names (compile, baseline, throughput, references, accuracy, scipy, map, grad)")
    ap.add_argument("--no-write", action="store_true", help="print the results instead of writing BENCHMARKS.md / results.json")
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--report", type=Path, default=REPORT)
    ap.add_argument("--render-only", action="store_true", help="rewrite the report from an existing results file")
    opts = ap.parse_args(argv)
    if opts.render_only:
        from benchmarks.report import render

        opts.report.write_text(render(json.loads(opts.results.read_text())))
        _keep_issue11_section(opts.report)
        return 0
    n_cores = os.cpu_count() or 1
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    only = set(opts.only.split(",")) if opts.only else None
    results = {"meta": {"quick": opts.quick, "started": time.strftime("%Y-%m-%d %H:%M:%S"), "cpu_count": n_cores,
                        "platform": platform.platform(), "python": platform.python_version(),
                        "cpu": _cpu_name(), "load_average_start": list(os.getloadavg())}, "tasks": []}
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
    results["meta"]["wall_s"] = time.perf_counter() - t_start
    results["meta"]["load_average_end"] = list(os.getloadavg())
    from benchmarks.report import render

    text = render(results)
    if opts.no_write:
        print(text)
    else:
        opts.results.write_text(json.dumps(results, indent=1) + "\n")
        opts.report.write_text(text)
        _keep_issue11_section(opts.report)
        log(f"wrote {opts.report} and {opts.results} ({results['meta']['wall_s']:.0f} s)")
    return 0


def _keep_issue11_section(report: Path) -> None:
    """Re-insert the section of ``benchmarks.issue11`` (from its results file) into a rewritten report."""
    from benchmarks import issue11

    if report == REPORT and issue11.RESULTS.exists():
        issue11._write_section(json.loads(issue11.RESULTS.read_text()))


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


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    sys.exit(main())

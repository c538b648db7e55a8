"""Benchmark task of the latency suite (run by ``benchmarks.latency`` through ``benchmarks.tasks``):
a small map end to end, ``furuta-jax map`` as a fresh process with an empty and with a warm compilation
cache, next to the brute-force C reference (``benchmarks.c_ref``) on the same initial states, import
times, and the C step's cost per trajectory-step.

Every timing is the wall time of a fresh process seen from this one (spawn to exit), repeated
``a["reps"]`` times in rounds (CLI cold, CLI warm, each C run, then the next round), so all see the
same machine load; the report takes the minimum.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import workload as W

ROOT = Path(__file__).resolve().parents[1]
C_RUNS = (("rk4", "reference"), ("lawson_rk4", "map"))
"""The C runs on the map's points: RK4 at the reference step, Lawson RK4 at the step the map used."""


def _env(code: str | None = None, **extra) -> dict:
    """This process's environment for a fresh ``python``: the checkout (or ``code``, a folder
    holding an earlier commit's ``furuta_jax`` and ``tuning``) first on PYTHONPATH, and no
    XLA_FLAGS (the benchmark runner adds its own; the furuta-jax command sets its options itself,
    as it does for a user)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["PYTHONPATH"] = os.pathsep.join([code or str(ROOT), *([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])])
    env.update(extra)
    return env


def _byte_compile(*folders) -> None:
    """Python's bytecode of the timed code, written ahead as ``pip install`` does for a user's package
    (the C program too is compiled before it is timed): else a process run with
    ``PYTHONDONTWRITEBYTECODE`` (as on the benchmark machine) compiles every module from source, about
    0.15 s of a fresh map."""
    import compileall

    for folder in folders:
        for package in ("furuta_jax", "tuning"):
            if (Path(folder) / package).is_dir():
                compileall.compile_dir(str(Path(folder) / package), quiet=2)


def _process_s(cmd, env) -> float:
    """Wall seconds of ``cmd`` as a fresh process; ``RuntimeError`` with its stderr if it fails."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall


def _folder_size(path: Path) -> dict:
    files = [p for p in path.rglob("*") if p.is_file()]
    return {"files": len(files), "bytes": int(sum(p.stat().st_size for p in files))}


def _agree(a, b) -> dict:
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    return {"points": int(a.size), "equal_fraction": float(np.mean(a == b)), "differ": int(np.sum(a != b))}


def _same_npz(a: Path, b: Path) -> bool:
    """Whether two ``map.npz`` files hold the same arrays, bit for bit (NaN equal to NaN)."""
    with np.load(a) as x, np.load(b) as y:
        if sorted(x.files) != sorted(y.files):
            return False
        return all(np.array_equal(x[k], y[k], equal_nan=x[k].dtype.kind == "f") for k in x.files)


def _npz_agreement(a: Path, b: Path) -> dict:
    """How two ``map.npz`` files agree: their statuses equal, and the largest difference of their float
    arrays relative to the larger magnitude of the two (0 where both are equal, NaN with NaN)."""
    with np.load(a) as x, np.load(b) as y:
        worst = 0.0
        for k in x.files:
            if x[k].dtype.kind != "f" or x[k].shape != y[k].shape:
                continue
            both = np.isfinite(x[k]) & np.isfinite(y[k])
            if not np.array_equal(both, np.isfinite(x[k])) or not np.array_equal(both, np.isfinite(y[k])):
                return {"status_equal": bool(np.array_equal(x["status"], y["status"])), "max_rel": float("inf")}
            d = np.abs(x[k][both] - y[k][both])
            scale = np.maximum(np.abs(x[k][both]), np.abs(y[k][both]))
            worst = max(worst, float(np.max(np.where(d > 0, d / np.where(scale > 0, scale, 1.0), 0.0), initial=0.0)))
        return {"status_equal": bool(np.array_equal(x["status"], y["status"])), "max_rel": worst}


def _step_costs(c_ref, c, a) -> list[dict]:
    """ns per trajectory-step of the C loop alone (no early stop, ICs that stay alive), RK4 at the
    reference step and Lawson RK4 at furuta-jax's fast step, scalar and SIMD lanes."""
    rows = []
    for solver, dt in (("rk4", W.REFERENCE_DT), ("lawson_rk4", W.FAST_DT)):
        for simd in (False, True):
            for threads in sorted({1, a["threads"]}):
                for n in a["sizes"]:
                    steps = a["steps_n1"] if n == 1 else a["steps_batch"]
                    z0 = W.throughput_ics(n)
                    runs = [c_ref.run(c, z0, 1.0, dt, steps, early_exit=False, solver=solver, threads=threads, simd=simd)
                            for _ in range(a["reps"])]
                    loop = W.stats([r.compute_s for r in runs])
                    rows.append({"impl": "c", "layout": "simd" if simd else "scalar", "solver": solver, "dt": dt,
                                 "threads": threads, "n": n, "steps": steps, "loop_s": loop,
                                 "process_s": W.stats([r.process_s for r in runs]), "mvec": runs[0].mvec,
                                 "ns_per_traj_step": {k: loop[k] / (n * steps) * 1e9 for k in ("median", "min", "max")}})
    return rows


_PHASE_EVENTS = {"trace_s": "/jax/core/compile/jaxpr_trace_duration", "lower_s": "/jax/core/compile/jaxpr_to_mlir_module_duration",
                 "xla_compile_s": "/jax/core/compile/backend_compile_duration",
                 "cache_read_s": "/jax/compilation_cache/cache_retrieval_time_sec"}


def phases(out_dir: str, grid: int) -> dict:
    """Where a ``furuta-jax map --grid GRID`` process spends its time, phase by phase, with the CLI's
    process settings (run in a fresh process by :func:`task_startup`, after a cold run filled the
    cache): imports, ``MapSpec.validate`` (the step-size rule), ``run_map``; in each, the seconds JAX
    reports for tracing, lowering, XLA compilation and cache reads (``jax.monitoring``)."""
    import collections
    import importlib

    t0 = time.perf_counter()
    importlib.import_module("furuta_jax.cli.main")._configure_process()
    import jax

    jax.config.update("jax_enable_x64", True)
    from furuta_jax.maps import MapSpec, run_map

    out = {"imports_s": time.perf_counter() - t0}
    seen = collections.defaultdict(float)
    jax.monitoring.register_event_duration_secs_listener(lambda event, secs, **kw: seen.__setitem__(event, seen[event] + secs))
    def phase(name, fn):
        before = dict(seen)
        t0 = time.perf_counter()
        value = fn()
        wall = time.perf_counter() - t0
        parts = {k: seen[e] - before.get(e, 0.0) for k, e in _PHASE_EVENTS.items()}
        out[name] = {"wall_s": wall, **parts, "rest_s": wall - sum(parts.values())}
        return value

    spec = phase("validate", lambda: MapSpec(grid=grid).validate())
    phase("run_map", lambda: run_map(out_dir, spec, progress=False))
    return out


def task_startup(a):
    from benchmarks import c_ref, numpy_ref
    from furuta_jax.maps import MapSpec
    from furuta_jax.maps.store import load_map

    py = sys.executable
    out = {"grid": a["grid"], "threads": a["threads"], "reps": a["reps"], "python": py}
    _byte_compile(ROOT, *([a["before_code"]] if a.get("before_code") else []))
    out["bytecode_ahead"] = True  # as a pip-installed package has it
    imports = {"python -c pass": [py, "-c", "pass"], "python -c 'import jax'": [py, "-c", "import jax"],
               "python -c 'import furuta_jax'": [py, "-c", "import furuta_jax"]}
    out["imports_s"] = {name: W.stats([_process_s(cmd, _env()) for _ in range(a["reps"])]) for name, cmd in imports.items()}
    t0 = time.perf_counter()
    c_ref.build()
    out["c_build_s"] = time.perf_counter() - t0  # 0 when the program was already in its cache folder

    spec = MapSpec(grid=a["grid"]).validate()
    c = numpy_ref.constants(spec.build_controller("ndo_smc"), spec.plant(), spec.sim_config())
    cli = [py, "-m", "furuta_jax.cli", "map", "--grid", str(a["grid"]), "--no-progress"]
    before = a.get("before_code")  # the command of an earlier commit, run in the same rounds
    runs = [("cli_cold", None), ("cli_warm", None)] + ([("before_cold", before), ("before_warm", before)] if before else [])
    times = {name: [] for name, _ in runs}
    loads = []
    c_times: dict[str, dict[str, list]] = {}
    labels, work = {}, Path(a["work"]) / "startup"
    for r in range(a["reps"]):
        loads.append(os.getloadavg()[0])
        for name, code in runs:
            cache = work / f"cache_{name.split('_')[0]}_{r}"  # empty: a fresh folder every round and code
            folder = work / f"{name}_{r}"
            times[name].append(_process_s([*cli, "--out", str(folder)], _env(code, FURUTA_JAX_CACHE_DIR=str(cache))))
            m = load_map(folder / "ndo_smc" / "map.npz")
            labels.setdefault(name, m["status"])
            if r == 0 and name == "cli_cold":
                out["cache_after_cold"] = _folder_size(cache)
                ics, map_dt = m["ics"], float(m["config"]["dt"])
                out["map"] = {"points": int(len(ics)), "dt": map_dt, "solver": m["config"]["solver"],
                              "t_final": float(m["config"]["t_final"]), "ics_equal_spec": bool(np.array_equal(ics, spec.initial_conditions())),
                              "stabilized_fraction": float(np.mean(m["status"] == 0))}
        for solver, which in C_RUNS:
            dt = W.REFERENCE_DT if which == "reference" else map_dt
            n_steps = int(round(spec.t_final / dt))
            for simd in (False, True):
                key = f"{solver}_{dt:g}_{'simd' if simd else 'scalar'}"
                t0 = time.perf_counter()
                res = c_ref.run(c, ics, 1.0, dt, n_steps, early_exit=True, solver=solver, threads=a["threads"], simd=simd)
                wrapped = time.perf_counter() - t0
                rec = c_times.setdefault(key, {"process_s": [], "loop_s": [], "wrapper_s": [], "solver": solver, "dt": dt,
                                               "steps": n_steps, "layout": "simd" if simd else "scalar", "threads": res.threads})
                rec["process_s"].append(res.process_s)
                rec["loop_s"].append(res.compute_s)
                rec["wrapper_s"].append(wrapped)
                labels.setdefault(key, res.status.reshape(labels["cli_cold"].shape))
    out["cli_s"] = {k: W.stats(v) for k, v in times.items()}
    out["load_1min"] = {"rounds": loads, "end": os.getloadavg()[0]}
    if before:
        out["before_commit"] = a.get("before_commit")
        after, before_npz = work / "cli_cold_0" / "ndo_smc" / "map.npz", work / "before_cold_0" / "ndo_smc" / "map.npz"
        out["before_map_identical"] = _same_npz(after, before_npz)
        out["before_map_agreement"] = _npz_agreement(after, before_npz)
    # The phases of a warm run (the last round's cache), in a fresh process.
    last = work / f"cache_cli_{a['reps'] - 1}"
    proc = subprocess.run([py, "-m", "benchmarks.tasks_startup", str(work / "phases"), str(a["grid"])],
                          env=_env(FURUTA_JAX_CACHE_DIR=str(last)), cwd=tempfile.gettempdir(), capture_output=True, text=True)
    lines = [l for l in proc.stdout.splitlines() if l.startswith("PHASES ")]
    out["warm_phases"] = json.loads(lines[-1][len("PHASES "):]) if lines else {"error": proc.stderr[-2000:]}
    out["c_map"] = {k: {**{f: v[f] for f in ("solver", "dt", "steps", "layout", "threads")},
                        **{f: W.stats(v[f]) for f in ("process_s", "loop_s", "wrapper_s")}} for k, v in c_times.items()}
    ref = labels["cli_cold"]
    out["labels"] = {f"{k}_vs_furuta_jax_map": _agree(v, ref) for k, v in labels.items() if k != "cli_cold"}
    out["step_costs"] = _step_costs(c_ref, c, a) if a.get("step_costs", True) else []
    return out


if __name__ == "__main__":
    print("PHASES " + json.dumps(phases(sys.argv[1], int(sys.argv[2]))), flush=True)


def task_reproduce(a):
    """``furuta-jax reproduce`` end to end as a fresh process, with an empty compilation cache
    (cold: every program traced and compiled) and again with that cache warm, ``a["reps"]`` rounds;
    the two runs' Table 1 must agree (same numbers, the cache only skips compilation)."""
    import shutil

    py = sys.executable
    rounds = []
    tables = []
    for _ in range(a["reps"]):
        with tempfile.TemporaryDirectory() as tmp:
            env = _env(FURUTA_JAX_CACHE_DIR=str(Path(tmp) / "cache"))
            row = {}
            for kind in ("cold", "warm"):
                out = Path(tmp) / kind
                row[kind] = _process_s([py, "-m", "furuta_jax.cli", "reproduce", "--out", str(out), "--no-progress"], env)
                tables.append(json.loads((out / "table1.json").read_text())["rows"])
                shutil.rmtree(out)
            rounds.append(row)
    same = all(t == tables[0] for t in tables)
    return {"reps": a["reps"], "cold_s": W.stats([r["cold"] for r in rounds]), "warm_s": W.stats([r["warm"] for r in rounds]),
            "tables_equal": same}

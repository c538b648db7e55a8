"""Benchmark tasks, each run in its own process by ``benchmarks.run`` and ``benchmarks.latency``.

``python -m benchmarks.tasks NAME '{json args}'`` prints one line ``RESULT {json}``.
A separate process per task gives each its own XLA device count (set through
``XLA_FLAGS`` before JAX starts), its own peak RSS and a cold compilation cache.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from benchmarks import workload as W

RESULT_PREFIX = "RESULT "




def task_throughput(a):
    import jax
    import jax.numpy as jnp

    from furuta_jax import simulate_batch

    ndev = jax.device_count()
    ctrl, plant = W.paper_setup()
    rows = []
    plan = [("lawson_rk4", W.FAST_DT, a["sizes"]), ("rk4", W.REFERENCE_DT, [n for n in a["sizes"] if n >= a["rk4_min_n"]])]
    for solver, dt, sizes in plan:
        for dtype in ("float64", "float32"):
            for n in sizes:
                if n % ndev:
                    continue
                steps = W.steps_for(n / ndev, 3e-7, a["target_s"])
                cfg = W.config(steps * dt, solver, dt)
                block = W.default_block()
                f = W.batched_function(ctrl, plant, cfg, ndev, block=block if block and n / ndev > block else None)
                z0 = jnp.asarray(W.throughput_ics(n), dtype)
                en = jnp.ones(n, dtype)
                t0 = time.perf_counter()
                W.block(f(z0, en))
                first = time.perf_counter() - t0
                t = W.timed(lambda: W.block(f(z0, en)), a["reps"])
                rows.append(W.rate_row("furuta_jax", solver, dt, dtype, n, ndev, steps, t, first_call_s=first))
    if ndev == 1:
        # The public entry point on the same workload (validation and a vmapped batch, one device).
        n = 1024
        steps = W.steps_for(n, 3e-7, a["target_s"])
        cfg = W.config(steps * W.FAST_DT)
        z0 = W.throughput_ics(n)
        W.block(simulate_batch(ctrl, plant, z0, cfg).status)
        t = W.timed(lambda: W.block(simulate_batch(ctrl, plant, z0, cfg).status), a["reps"])
        rows.append(W.rate_row("simulate_batch", "lawson_rk4", W.FAST_DT, "float64", n, 1, steps, t))
    return {"devices": ndev, "rows": rows, "peak_rss_mb": W.peak_rss_mb()}




def task_references(a):
    """NumPy and numba forward throughput (RK4 at the reference step, same equations)."""
    from benchmarks import numpy_ref

    ctrl, plant = W.paper_setup()
    c = numpy_ref.constants(ctrl, plant, W.config(1.0))
    rows = []
    try:
        from benchmarks import numba_ref
    except ImportError as e:  # the bench extra is optional
        numba_ref, numba_error = None, str(e)
    if numba_ref is not None:
        t0 = time.perf_counter()
        numba_ref.run(c, W.throughput_ics(2), 1.0, W.REFERENCE_DT, 5)
        compile_s = time.perf_counter() - t0
        numba_ref.run(c, W.throughput_ics(2), 1.0, W.FAST_DT, 5, solver="lawson_rk4")
        all_threads = numba_ref.threads()
        # RK4 at the reference step on every core, then the same Lawson RK4 step as furuta-jax's
        # fast setting (like-for-like per-step cost) on one thread and on every core.
        plan = [("rk4", W.REFERENCE_DT, all_threads, n) for n in a["sizes"]]
        plan += [("lawson_rk4", W.FAST_DT, th, n) for th in sorted({1, all_threads}) for n in a["sizes"]]
        for solver, dt, th, n in plan:
            numba_ref.numba.set_num_threads(th)
            steps = W.steps_for(n / th, 3.5e-7, a["target_s"], lo=50, hi=20000)
            z0 = W.throughput_ics(n)
            t = W.timed(lambda: numba_ref.run(c, z0, 1.0, dt, steps, early_exit=False, solver=solver), a["reps"])
            rows.append(W.rate_row("numba", solver, dt, "float64", n, th, steps, t))
        numba_ref.numba.set_num_threads(all_threads)
        numba_info = {"threads": all_threads, "compile_s": compile_s, "version": __import__("numba").__version__}
    else:
        numba_info = {"error": numba_error}
    for n in a["numpy_sizes"]:
        steps = W.steps_for(n, 1.2e-6, a["target_s"], lo=20, hi=2000)
        z0 = W.throughput_ics(n)
        t = W.timed(lambda: numpy_ref.simulate(c, z0, 1.0, W.REFERENCE_DT, steps), max(2, a["reps"] - 2))
        rows.append(W.rate_row("numpy", "rk4", W.REFERENCE_DT, "float64", n, 1, steps, t))
    return {"rows": rows, "numba": numba_info, "numpy_version": np.__version__}


# ----------------------------------------------------------------------------- accuracy


def task_accuracy(a):
    """Table 1 (NDO-SMC, IC-(1), IC-(2), varied plant, disturbances) against RK4 at dt = 1e-5,
    and the test-style agreement of the NumPy / numba references with furuta_jax."""
    import jax.numpy as jnp

    import furuta_jax as fj
    from benchmarks import numpy_ref

    ctrl, plant = W.paper_setup()
    ics = np.stack([fj.paper.IC1, fj.paper.IC2])
    T = a["table_t"]
    settings = [("fine", "rk4", W.FINE_DT, "float64"), ("rk4_reference", "rk4", W.REFERENCE_DT, "float64"),
                ("fast", "lawson_rk4", W.FAST_DT, "float64"), ("fast_float32", "lawson_rk4", W.FAST_DT, "float32"),
                ("lawson_2e-3", "lawson_rk4", 2e-3, "float64"), ("lawson_5e-3", "lawson_rk4", 5e-3, "float64")]
    table = {}
    for name, solver, dt, dtype in settings:
        cfg = W.config(T, solver, dt)
        t0 = time.perf_counter()
        r = fj.simulate_batch(ctrl, plant, jnp.asarray(ics, dtype), cfg)
        m = np.asarray(r.metrics, dtype=np.float64)
        table[name] = {"solver": solver, "dt": dt, "dtype": dtype, "wall_s": time.perf_counter() - t0,
                       "status": [fj.STATUS_NAMES[int(s)] for s in np.asarray(r.status)], "metrics": m.tolist()}
    fine = np.asarray(table["fine"]["metrics"])
    for name, row in table.items():
        rel = np.abs(np.asarray(row["metrics"]) - fine) / np.abs(fine)
        row["max_rel_change"] = float(rel.max())
        row["max_rel_change_per_ic"] = rel.reshape(2, -1).max(axis=1).tolist()
        row["max_rel_change_per_index"] = rel.max(axis=0).tolist()  # (2, 4)

    # The references against furuta_jax: 0.2 s on varied ICs (some diverge), disturbance on/off.
    z0 = np.array([fj.paper.IC1, fj.paper.IC2, [0.3, 0.5, -1.3, 2.0], [-2.0, 0.0, 1.5, 0.0], [3.0, 1.0, 0.2, -3.0],
                   [0.0, 0.0, 1.56, 0.0], [1.0, -2.0, -0.4, 5.0], [-0.5, 0.0, 0.9, 0.0]])
    en = np.array([1, 1, 0, 1, 1, 0, 1, 1], dtype=float)
    cfg = W.config(a["check_t"], "rk4", W.REFERENCE_DT)
    r = fj.simulate_batch(ctrl, plant, z0, cfg, disturbance_scale=en)
    st_j, m_j = np.asarray(r.status), np.asarray(r.metrics)
    c = numpy_ref.constants(ctrl, plant, cfg)
    checks = {}
    st, m, _ = numpy_ref.simulate(c, z0, en, cfg.dt, cfg.n_steps)
    checks["numpy"] = _agreement(st, m, st_j, m_j)
    try:
        from benchmarks import numba_ref

        st, m, _ = numba_ref.run(c, z0, en, cfg.dt, cfg.n_steps, early_exit=False)
        checks["numba"] = _agreement(st, m, st_j, m_j)
        # Whole Table 1 horizon at the reference step, numba against furuta_jax.
        cfg20 = W.config(T, "rk4", W.REFERENCE_DT)
        st, m, _ = numba_ref.run(c, ics, 1.0, cfg20.dt, cfg20.n_steps, early_exit=False)
        ref = np.asarray(fj.simulate_batch(ctrl, plant, ics, cfg20).metrics)
        checks["numba_table1_20s"] = {"max_rel_diff": float(np.max(np.abs(m - ref) / np.abs(ref)))}
    except ImportError as e:
        checks["numba"] = {"error": str(e)}
    return {"table": table, "reference_checks": checks, "check_t": a["check_t"], "table_t": T}


def _agreement(st, m, st_j, m_j):
    ok = np.isfinite(m_j) & (m_j != 0)
    rel = np.abs(m - m_j)[ok] / np.abs(m_j)[ok]
    return {"status_equal": bool(np.array_equal(st, st_j)), "max_rel_diff": float(rel.max()), "n": int(len(st))}


# ----------------------------------------------------------------------------- scipy


def task_scipy(a):
    """scipy.integrate.solve_ivp on the same closed-loop right-hand side (jitted), a few trajectories."""
    import jax
    import jax.numpy as jnp
    import scipy
    from scipy.integrate import solve_ivp

    import furuta_jax as fj
    from furuta_jax.sim.simulation import closed_loop_rhs, initial_state

    ctrl, plant = W.paper_setup()
    dist = fj.SimConfig().disturbance
    f = jax.jit(lambda t, x: closed_loop_rhs(ctrl, plant, dist, t, x)[0])
    jac = jax.jit(jax.jacfwd(lambda t, x: closed_loop_rhs(ctrl, plant, dist, t, x)[0], argnums=1))
    fun = lambda t, x: np.asarray(f(t, x))  # noqa: E731
    jfun = lambda t, x: np.asarray(jac(t, x))  # noqa: E731
    ics = [fj.paper.IC1, fj.paper.IC2, np.array([-1.0, 0.0, 0.8, 0.0])]
    x0s = [np.asarray(initial_state(ctrl, jnp.asarray(z))) for z in ics]
    fun(0.0, x0s[0]), jfun(0.0, x0s[0])  # compile
    rows = []
    for method, T, kw in (("LSODA", a["t_stiff"], {"jac": jfun}), ("Radau", a["t_stiff"], {"jac": jfun}), ("RK45", a["t_explicit"], {})):
        walls, nfev = [], []
        for x0 in x0s:
            t0 = time.perf_counter()
            sol = solve_ivp(fun, (0.0, T), x0, method=method, rtol=1e-8, atol=1e-10, **kw)
            walls.append(time.perf_counter() - t0)
            nfev.append(int(sol.nfev))
        s = W.stats(np.asarray(walls) / T)
        rows.append({"method": method, "t_final": T, "rtol": 1e-8, "atol": 1e-10, "n_traj": len(x0s),
                     "s_per_sim_s_per_traj": s, "nfev": nfev})
    # furuta_jax on one trajectory of the same length, for the ratio (fast setting and reference).
    for solver, dt in (("lawson_rk4", W.FAST_DT), ("rk4", W.REFERENCE_DT)):
        cfg = W.config(a["t_stiff"], solver, dt)
        z = jnp.asarray(ics[0])
        fj.simulate(ctrl, plant, z, cfg).status.block_until_ready()
        t = W.timed(lambda: fj.simulate(ctrl, plant, z, cfg).status.block_until_ready(), 5)
        rows.append({"method": f"furuta_jax {solver} dt={dt:g}", "t_final": a["t_stiff"], "n_traj": 1,
                     "s_per_sim_s_per_traj": {k: v / a["t_stiff"] for k, v in t.items() if k != "n"}})
    return {"rows": rows, "scipy_version": scipy.__version__}


# ----------------------------------------------------------------------------- gradients


from benchmarks.tasks_cost import task_baseline, task_compile, task_grad, task_map  # noqa: E402,F401
from benchmarks.tasks_fast import task_fine_labels, task_map_dt, task_single  # noqa: E402,F401
from benchmarks.tasks_startup import task_reproduce, task_startup  # noqa: E402,F401

TASKS = {name[5:]: fn for name, fn in globals().items() if name.startswith("task_")}


def main(argv=None):
    import jax

    # float64 as the furuta-jax command runs (importing furuta_jax no longer turns it on; a
    # task that wants float32 passes float32 arrays).
    jax.config.update("jax_enable_x64", True)
    argv = sys.argv[1:] if argv is None else argv
    name, args = argv[0], json.loads(argv[1]) if len(argv) > 1 else {}
    t0 = time.perf_counter()
    result = TASKS[name](args)
    result["task_wall_s"] = time.perf_counter() - t0
    result["load_average_end"] = W.load_average()
    result.setdefault("peak_rss_mb", W.peak_rss_mb())
    result.setdefault("jax_devices", W.device_info())
    print(RESULT_PREFIX + json.dumps(result), flush=True)


if __name__ == "__main__":
    main()

"""Benchmark tasks, each run in its own process by ``benchmarks.run``.

``python -m benchmarks.tasks NAME '{json args}'`` prints one line ``RESULT {json}``.
A separate process per task gives each its own XLA device count (set through
``XLA_FLAGS`` before JAX starts), its own peak RSS and a cold compilation cache.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import workload as W

RESULT_PREFIX = "RESULT "


def _steps_for(n: int, per_traj_step_s: float, target_s: float, lo: int = 50, hi: int = 5000) -> int:
    overhead = 10e-6  # per step, small batches
    return int(min(hi, max(lo, round(target_s / (n * per_traj_step_s + overhead)))))


# ----------------------------------------------------------------------------- forward throughput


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
                steps = _steps_for(n / ndev, 3e-7, a["target_s"])
                cfg = W.config(steps * dt, solver, dt)
                f = W.batched_function(ctrl, plant, cfg, ndev, block=1024 if n / ndev > 1024 else None)
                z0 = jnp.asarray(W.throughput_ics(n), dtype)
                en = jnp.ones(n, dtype)
                t0 = time.perf_counter()
                W.block(f(z0, en))
                first = time.perf_counter() - t0
                t = W.timed(lambda: W.block(f(z0, en)), a["reps"])
                rows.append(_rate_row("furuta_jax", solver, dt, dtype, n, ndev, steps, t, first_call_s=first))
    if ndev == 1:
        # The public entry point on the same workload (validation and a vmapped batch, one device).
        n = 1024
        steps = _steps_for(n, 3e-7, a["target_s"])
        cfg = W.config(steps * W.FAST_DT)
        z0 = W.throughput_ics(n)
        W.block(simulate_batch(ctrl, plant, z0, cfg).status)
        t = W.timed(lambda: W.block(simulate_batch(ctrl, plant, z0, cfg).status), a["reps"])
        rows.append(_rate_row("simulate_batch", "lawson_rk4", W.FAST_DT, "float64", n, 1, steps, t))
    return {"devices": ndev, "rows": rows, "peak_rss_mb": W.peak_rss_mb()}


def _rate_row(impl, solver, dt, dtype, n, ndev, steps, t, **extra):
    med = t["median"]
    return {"impl": impl, "solver": solver, "dt": dt, "dtype": dtype, "n": n, "devices": ndev, "steps": steps,
            "time_s": t, "ns_per_traj_step": {k: t[k] / (n * steps) * 1e9 for k in ("median", "min", "max")},
            "traj_sim_s_per_s": n * steps * dt / med, **extra}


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
        for n in a["sizes"]:
            steps = _steps_for(n / numba_ref.threads(), 3.5e-7, a["target_s"], lo=50, hi=20000)
            z0 = W.throughput_ics(n)
            t = W.timed(lambda: numba_ref.run(c, z0, 1.0, W.REFERENCE_DT, steps, early_exit=False), a["reps"])
            rows.append(_rate_row("numba", "rk4", W.REFERENCE_DT, "float64", n, numba_ref.threads(), steps, t))
        numba_info = {"threads": numba_ref.threads(), "compile_s": compile_s, "version": __import__("numba").__version__}
    else:
        numba_info = {"error": numba_error}
    for n in a["numpy_sizes"]:
        steps = _steps_for(n, 1.2e-6, a["target_s"], lo=20, hi=2000)
        z0 = W.throughput_ics(n)
        t = W.timed(lambda: numpy_ref.simulate(c, z0, 1.0, W.REFERENCE_DT, steps), max(2, a["reps"] - 2))
        rows.append(_rate_row("numpy", "rk4", W.REFERENCE_DT, "float64", n, 1, steps, t))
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
    r = fj.simulate_batch(ctrl, plant, z0, cfg, disturbance=en)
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
    from furuta_jax.simulation import closed_loop_rhs, initial_state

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


def _objective_factory(ctrl, plant, z0, cfg):
    """Mean over rollouts of ITSE(phi1) + ITSE(phi2), a function of the NdoSmc leaves p, c1, c2, gamma."""
    import jax
    import jax.numpy as jnp

    from furuta_jax import rollout

    z0 = jnp.asarray(z0)

    def objective(theta):
        c = dataclasses.replace(ctrl, p=theta["p"], c1=theta["c1"], c2=theta["c2"], gamma=theta["gamma"])
        r = jax.vmap(lambda z: rollout(c, plant, z, cfg))(z0)
        return jnp.mean(r.metrics[:, 0, 3] + r.metrics[:, 1, 3])

    theta = {"p": ctrl.p, "c1": ctrl.c1, "c2": ctrl.c2, "gamma": ctrl.gamma}
    return objective, theta


def task_grad(a):
    import jax

    ctrl, plant = W.paper_setup()
    rows = []
    for n, T in a["cases"]:
        kw = {"checkpoint": a["checkpoint"]}
        if a["checkpoint"]:
            kw["chunk"] = a["chunk"]
        cfg = W.config(T, **kw)
        objective, theta = _objective_factory(ctrl, plant, W.tuning_ics(n), cfg)
        fwd = jax.jit(objective)
        vg = jax.jit(jax.value_and_grad(objective))
        t0 = time.perf_counter()
        W.block(fwd(theta))
        fwd_first = time.perf_counter() - t0
        rss_fwd = W.peak_rss_mb()
        t0 = time.perf_counter()
        value, grad = W.block(vg(theta))
        grad_first = time.perf_counter() - t0
        tf = W.timed(lambda: W.block(fwd(theta)), a["reps"])
        tg = W.timed(lambda: W.block(vg(theta)), a["reps"])
        rows.append({"rollouts": n, "t_final": T, "checkpoint": a["checkpoint"], "chunk": a.get("chunk"),
                     "forward_s": tf, "value_and_grad_s": tg, "ratio": tg["median"] / tf["median"],
                     "forward_first_call_s": fwd_first, "grad_first_call_s": grad_first,
                     "peak_rss_after_forward_mb": rss_fwd, "peak_rss_mb": W.peak_rss_mb(), "value": float(value),
                     "grad": {k: np.asarray(v).tolist() for k, v in grad.items()}})
    return {"rows": rows}


# ----------------------------------------------------------------------------- compile and retrace


def _compile_seconds(fn, *args):
    """(trace + lower seconds, XLA compile seconds) of jax.jit(fn) on these arguments."""
    import jax

    f = jax.jit(fn)
    t0 = time.perf_counter()
    lowered = f.lower(*args)
    t1 = time.perf_counter()
    lowered.compile()
    return t1 - t0, time.perf_counter() - t1


def task_compile(a):
    import jax
    import jax.numpy as jnp

    import furuta_jax as fj
    from furuta_jax import simulation

    ctrl, plant = W.paper_setup()
    out = {}
    z = jnp.asarray(fj.paper.IC1)
    zb = jnp.asarray(W.throughput_ics(64))
    (cl, ct), (pl, pt) = jax.tree_util.tree_flatten(ctrl), jax.tree_util.tree_flatten(plant)
    unflat = jax.tree_util.tree_unflatten
    cases = (("fast", fj.SimConfig.fast(), False), ("rk4_reference", fj.SimConfig(), False),
             ("fast_batch64", fj.SimConfig.fast(), True), ("fast_checkpointed_grad64", fj.SimConfig.fast(checkpoint=True), "grad"))
    for name, cfg, batch in cases:
        # The compiled programs of simulate / simulate_batch (leaves passed flat: tracing
        # the dataclasses directly through .lower() trips FurutaParams' validation).
        if batch == "grad":
            def fn(cl, pl, zb, cfg=cfg):
                def obj(c):
                    r = jax.vmap(lambda zz: fj.rollout(c, unflat(pt, pl), zz, cfg))(zb)
                    return jnp.mean(r.metrics[:, 0, 3] + r.metrics[:, 1, 3])
                return jax.value_and_grad(obj)(unflat(ct, cl))
            lower_s, compile_s = _compile_seconds(fn, cl, pl, zb)
            out[name] = {"trace_lower_s": lower_s, "compile_s": compile_s, "total_s": lower_s + compile_s}
            continue
        if batch:
            fn = lambda cl, pl, zb, cfg=cfg: simulation._run_batch(  # noqa: E731
                unflat(ct, cl), unflat(pt, [jnp.broadcast_to(jnp.asarray(v, zb.dtype), (64,)) for v in pl]), zb, cfg, jnp.ones(64), None)
            args = (cl, pl, zb)
            call = lambda cfg=cfg: fj.simulate_batch(ctrl, plant, zb, cfg).status.block_until_ready()  # noqa: E731
        else:
            fn = lambda cl, pl, z, cfg=cfg: simulation._run(unflat(ct, cl), unflat(pt, pl), z, cfg)  # noqa: E731
            args = (cl, pl, z)
            call = lambda cfg=cfg: fj.simulate(ctrl, plant, z, cfg).status.block_until_ready()  # noqa: E731
        t0 = time.perf_counter()
        call()
        first = time.perf_counter() - t0
        again = W.timed(call, 2)
        lower_s, compile_s = _compile_seconds(fn, *args)
        out[name] = {"first_call_s": first, "run_s": again["median"], "trace_lower_s": lower_s, "compile_s": compile_s,
                     "total_s": lower_s + compile_s}

    # No retrace when only values change: the jit caches do not grow, and a trace counter
    # around rollout stays at 1.
    cfg = fj.SimConfig.fast()
    before = (simulation._run_jit._cache_size(), simulation._run_batch_jit._cache_size())
    if a.get("explain"):
        jax.config.update("jax_explain_cache_misses", True)
    f64 = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731  (same types as the paper's leaves)
    variants = {
        "gains": dataclasses.replace(ctrl, c1=f64(12.0), c2=f64(7.0), gamma=f64(0.6), p=f64([500.0, 20000.0, 40.0, 1200.0])),
        "Omega": dataclasses.replace(ctrl, Omega=f64(0.1)),
    }
    for c in variants.values():
        fj.simulate(c, plant, z, cfg).status.block_until_ready()
        fj.simulate_batch(c, plant, zb, cfg).status.block_until_ready()
    fj.simulate(ctrl, plant, jnp.asarray(fj.paper.IC2), cfg).status.block_until_ready()
    fj.simulate(ctrl, fj.FurutaParams.paper(), z, cfg).status.block_until_ready()
    fj.simulate_batch(ctrl, fj.FurutaParams.paper(), W.throughput_ics(64, seed=1), cfg,
                      disturbance=np.ones(64)).status.block_until_ready()
    after = (simulation._run_jit._cache_size(), simulation._run_batch_jit._cache_size())
    traces = []

    def counted(c, p, z0):
        traces.append(1)
        return fj.rollout(c, p, z0, cfg).metrics

    g = jax.jit(counted)
    for c in (ctrl, *variants.values()):
        for p in (plant, fj.FurutaParams.paper()):
            for z0 in (fj.paper.IC1, fj.paper.IC2):
                g(c, p, jnp.asarray(z0)).block_until_ready()
    out["retrace"] = {"simulate_cache_before_after": before + after, "no_retrace": before == after,
                      "rollout_trace_count": len(traces), "rollout_calls": 3 * 2 * 2}
    return out


# ----------------------------------------------------------------------------- maps


def task_map(a):
    """Time-to-map of the default map (compile included) on all devices, float64 and float32,
    interleaved with numba on a sub-grid of the same map so that both see the same machine load.

    Order: furuta_jax float64 (compile + run: the time to map), numba at the reference step,
    furuta_jax float64 again (compiled), numba again, ... (``a["rounds"]`` rounds), then
    furuta_jax float32, the fine numba reference and furuta_jax's own RK4 reference on the
    accuracy sub-grid.
    """
    import jax
    import jax.numpy as jnp

    ndev = jax.device_count()
    ctrl, plant = W.paper_setup()
    grid = a["grid"]
    z = W.map_ics(grid)
    n = len(z)
    work = Path(a["work"])
    out = {"devices": ndev, "grid": grid, "t_final": a["t_final"], "points": n}
    try:
        from benchmarks import numba_ref, numpy_ref

        c = numpy_ref.constants(ctrl, plant, W.config(a["t_final"]))
        t0 = time.perf_counter()
        numba_ref.run(c, W.throughput_ics(2), 1.0, W.REFERENCE_DT, 5)
        out["numba"] = {"threads": numba_ref.threads(), "compile_s": time.perf_counter() - t0, "grid": grid, "t_final": a["t_final"]}
    except ImportError as e:
        numba_ref, out["numba"] = None, {"error": str(e)}

    def numba_run(name, stride, dt):
        zs = W.map_ics(grid, stride)
        t0 = time.perf_counter()
        st, _, _ = numba_ref.run(c, zs, 1.0, dt, int(round(a["t_final"] / dt)), early_exit=True)
        wall = time.perf_counter() - t0
        np.save(work / f"numba_{name}.npy", st)
        return st, wall, len(zs)

    for dtype in ("float64", "float32"):
        cfg = W.config(a["t_final"], early_exit=True)
        zz, en = jnp.asarray(z, dtype), jnp.ones(n, dtype)
        t0 = time.perf_counter()
        f = W.batched_function(ctrl, plant, cfg, ndev, block=1024)
        compiled = f.lower(zz, en).compile()
        t1 = time.perf_counter()
        st = np.asarray(compiled(*f.args(zz, en))[0])
        t2 = time.perf_counter()
        np.save(work / f"map_fast_{dtype}.npy", st.reshape(grid, grid))
        runs, nb_walls = [t2 - t1], []
        if dtype == "float64" and numba_ref is not None:
            for r in range(a["rounds"]):
                st_nb, wall, n_nb = numba_run("rk4_reference", a["ref_stride"], W.REFERENCE_DT)
                nb_walls.append(wall)
                if r + 1 < a["rounds"]:
                    t3 = time.perf_counter()
                    W.block(compiled(*f.args(zz, en)))
                    runs.append(time.perf_counter() - t3)
            out["numba"]["rk4_reference"] = {
                "stride": a["ref_stride"], "dt": W.REFERENCE_DT, "points": n_nb, "wall_s": W.stats(nb_walls),
                "full_map_estimate_s": W.stats(np.asarray(nb_walls) * n / n_nb),
                "traj_sim_s_per_s": n_nb * a["t_final"] / float(np.median(nb_walls)),
                "stabilized_fraction": float(np.mean(st_nb == 0))}
        run = W.stats(runs)
        out[dtype] = {"time_to_map_s": t2 - t0, "compile_s": t1 - t0, "first_run_s": t2 - t1, "run_s": run,
                      "points_per_s": n / run["median"], "stabilized_fraction": float(np.mean(st == 0)),
                      "ns_per_traj_step": run["median"] / (n * cfg.n_steps) * 1e9,
                      "traj_sim_s_per_s": n * a["t_final"] / run["median"]}
    if numba_ref is not None:
        st_f, wall, n_f = numba_run("fine", a["fine_stride"], W.FINE_DT)
        out["numba"]["fine"] = {"stride": a["fine_stride"], "dt": W.FINE_DT, "points": n_f, "wall_s": W.stats([wall]),
                                "full_map_estimate_s": W.stats([wall * n / n_f]), "stabilized_fraction": float(np.mean(st_f == 0))}
    # The reference mode (RK4 at the printed gains' step) on the coarse accuracy sub-grid.
    stride = a["fine_stride"]
    zs = W.map_ics(grid, stride)
    cfg = W.config(a["t_final"], "rk4", W.REFERENCE_DT)
    pad = (-len(zs)) % ndev
    zp = np.concatenate([zs, np.repeat(zs[:1], pad, 0)])
    t0 = time.perf_counter()
    st, _ = W.batched_function(ctrl, plant, cfg, ndev)(jnp.asarray(zp), jnp.ones(len(zp)))
    st = np.asarray(st)[: len(zs)]
    out["rk4_reference_subgrid"] = {"stride": stride, "points": len(zs), "wall_s": time.perf_counter() - t0}
    np.save(work / "map_rk4_subgrid.npy", st)
    out["peak_rss_mb"] = W.peak_rss_mb()
    return out


# ----------------------------------------------------------------------------- before / after


def task_baseline(a):
    """The hot loop before this work (simulation.py of commit ``a["commit"]``, flat state,
    libm pow) against the current one, on the same workload, one device.

    ``a["variant"]``: ``"before"`` imports the old module from git and restores the old
    ``|x|**gamma`` in ``safe_power`` (the old module calls the public ``dynamics`` with
    ``jnp.sin``/``jnp.cos`` itself); ``"after"`` uses the installed furuta_jax.
    """
    import importlib.util
    import subprocess
    import tempfile

    import jax.numpy as jnp

    import furuta_jax as fj
    from furuta_jax import controllers

    if a["variant"] == "before":
        root = Path(__file__).resolve().parents[1]
        src = subprocess.run(["git", "show", f"{a['commit']}:furuta_jax/simulation.py"], cwd=root, capture_output=True,
                             text=True, check=True).stdout
        path = Path(tempfile.mkdtemp()) / "simulation_before.py"
        path.write_text(src)
        spec = importlib.util.spec_from_file_location("simulation_before", path)
        sim = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = sim
        spec.loader.exec_module(sim)

        def safe_power(x, gamma):
            ax = jnp.abs(x)
            nonzero = ax > 0
            return jnp.where(nonzero, jnp.where(nonzero, ax, 1.0) ** gamma, 0.0)

        controllers.safe_power = safe_power
    else:
        from furuta_jax import simulation as sim
    ctrl, plant = W.paper_setup()
    rows = []
    for solver, dt in (("rk4", W.REFERENCE_DT), ("lawson_rk4", W.FAST_DT)):
        for n in a["sizes"]:
            steps = _steps_for(n, a["per_step_guess"], a["target_s"], lo=20, hi=2000)
            cfg = sim.SimConfig(t_final=steps * dt, dt=dt, solver=solver)
            z0 = W.throughput_ics(n)
            t0 = time.perf_counter()
            r = sim.simulate_batch(ctrl, plant, z0, cfg)
            r.status.block_until_ready()
            first = time.perf_counter() - t0
            t = W.timed(lambda: sim.simulate_batch(ctrl, plant, z0, cfg).status.block_until_ready(), a["reps"])
            rows.append(_rate_row(f"simulate_batch ({a['variant']})", solver, dt, "float64", n, 1, steps, t, first_call_s=first,
                                  metrics_ic0=np.asarray(r.metrics)[0].tolist()))
    return {"variant": a["variant"], "rows": rows}


TASKS = {name[5:]: fn for name, fn in globals().items() if name.startswith("task_")}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    name, args = argv[0], json.loads(argv[1]) if len(argv) > 1 else {}
    t0 = time.perf_counter()
    result = TASKS[name](args)
    result["task_wall_s"] = time.perf_counter() - t0
    result["load_average_end"] = W.load_average()
    result.setdefault("peak_rss_mb", W.peak_rss_mb())
    print(RESULT_PREFIX + json.dumps(result), flush=True)


if __name__ == "__main__":
    main()

"""Benchmark tasks on cost beyond forward throughput: gradients, compilation, maps and the
pre-rewrite baseline (run by ``benchmarks.run`` through ``benchmarks.tasks``)."""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import workload as W


def _objective_factory(ctrl, plant, z0, cfg):
    """Mean over rollouts of ITSE(phi1) + ITSE(phi2), a function of the NdoSmc leaves p, c1, c2, gamma."""
    import jax
    import jax.numpy as jnp

    from furuta_jax import rollout

    try:  # the batch-level time loops where the code has them (tuning.objective uses them too)
        from furuta_jax import rollout_batch
    except ImportError:
        rollout_batch = None
    z0 = jnp.asarray(z0)

    def objective(theta):
        c = dataclasses.replace(ctrl, p=theta["p"], c1=theta["c1"], c2=theta["c2"], gamma=theta["gamma"])
        if rollout_batch is not None:
            r = rollout_batch(c, plant, z0, cfg)  # the shared plant's leaves are broadcast to the lanes
        else:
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
    from furuta_jax.sim import simulation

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
                      disturbance_scale=np.ones(64)).status.block_until_ready()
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
        f = W.batched_function(ctrl, plant, cfg, ndev, block=W.default_block())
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

    from furuta_jax import controllers

    if a["variant"] == "before":
        root = Path(__file__).resolve().parents[1]
        src = subprocess.run(["git", "show", f"{a['commit']}:furuta_jax/sim/simulation.py"], cwd=root, capture_output=True,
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
        from furuta_jax.sim import simulation as sim
    ctrl, plant = W.paper_setup()
    rows = []
    for solver, dt in (("rk4", W.REFERENCE_DT), ("lawson_rk4", W.FAST_DT)):
        for n in a["sizes"]:
            steps = W.steps_for(n, a["per_step_guess"], a["target_s"], lo=20, hi=2000)
            cfg = sim.SimConfig(t_final=steps * dt, dt=dt, solver=solver)
            z0 = W.throughput_ics(n)
            t0 = time.perf_counter()
            r = sim.simulate_batch(ctrl, plant, z0, cfg)
            r.status.block_until_ready()
            first = time.perf_counter() - t0
            t = W.timed(lambda: sim.simulate_batch(ctrl, plant, z0, cfg).status.block_until_ready(), a["reps"])
            rows.append(W.rate_row(f"simulate_batch ({a['variant']})", solver, dt, "float64", n, 1, steps, t, first_call_s=first,
                                  metrics_ic0=np.asarray(r.metrics)[0].tolist()))
    return {"variant": a["variant"], "rows": rows}

"""Benchmark tasks of the latency suite (single trajectories, the map's step, numba's Lawson step), run by
``benchmarks.latency`` through ``benchmarks.tasks``; each works with this checkout's furuta_jax
and with an earlier one's (``run_task(code=...)``), so before and after run side by side."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np

from benchmarks import workload as W


def _loop_kernels(compiled_text: str) -> dict:
    """Fused kernels in the compiled program and whether a loop was compiled as one function."""
    return {"fusions": len(re.findall(r" fusion\(", compiled_text)), "small_calls": compiled_text.count("xla_cpu_small_call")}


def task_single(a):
    """One trajectory of 20 s (IC-(1), fast setting) through simulate() and a jitted rollout,
    a batch of 8 through simulate_batch, and the per-step cost at N = 1024 (short horizon)."""
    import jax
    import jax.numpy as jnp

    import furuta_jax as fj

    ctrl, plant = W.paper_setup()
    cfg = W.config(a["t_final"])
    z = jnp.asarray(fj.paper.IC1)
    out = {"devices": jax.device_count(), "platform": jax.default_backend(), "steps": cfg.n_steps}
    t0 = time.perf_counter()
    r = fj.simulate(ctrl, plant, z, cfg)
    r.status.block_until_ready()
    out["simulate_first_s"] = time.perf_counter() - t0
    out["simulate_s"] = W.timed(lambda: fj.simulate(ctrl, plant, z, cfg).status.block_until_ready(), a["reps"])
    out["metrics_ic1"] = np.asarray(r.metrics).tolist()
    f = jax.jit(lambda zz: fj.rollout(ctrl, plant, zz, cfg).metrics)
    compiled = f.lower(z).compile()
    out["kernels"] = _loop_kernels(compiled.as_text())
    out["rollout_s"] = W.timed(lambda: compiled(z).block_until_ready(), a["reps"])
    out["batch_s"] = {}
    for size in a.get("batch_sizes", [8]):  # small batches against one trajectory
        zb = jnp.asarray(W.tuning_ics(size))
        fj.simulate_batch(ctrl, plant, zb, cfg).status.block_until_ready()
        out["batch_s"][str(size)] = W.timed(lambda: fj.simulate_batch(ctrl, plant, zb, cfg).status.block_until_ready(), a["reps"])
    out["batch8_s"] = out["batch_s"]["8"]
    n, steps = 1024, a["big_steps"]
    cfg_b = W.config(steps * W.FAST_DT)
    g = W.batched_function(ctrl, plant, cfg_b, 1, block=None)
    zz, en = jnp.asarray(W.throughput_ics(n)), jnp.ones(n)
    W.block(g(zz, en))
    t = W.timed(lambda: W.block(g(zz, en)), a["reps"])
    out["n1024"] = W.rate_row("furuta_jax", "lawson_rk4", W.FAST_DT, "float64", n, 1, steps, t)
    out["ns_per_step_single"] = out["rollout_s"]["min"] / cfg.n_steps * 1e9
    return out


def task_map_dt(a):
    """The default map (128 x 128, 10 s, NDO-SMC) through furuta_jax.maps.compute_map on all
    devices at step ``a["dt"]`` (``None``: the step-size rule's), compile included, in a fresh process."""
    import dataclasses

    import jax

    from furuta_jax import maps

    t0 = time.perf_counter()
    spec = maps.MapSpec(grid=a["grid"], t_final=a["t_final"])
    dt = a["dt"]
    if dt is None:
        from furuta_jax.sim.stepsize import auto_dt

        dt = auto_dt([spec.build_controller("ndo_smc")], spec.plant(), spec.solver, spec.t_final)
    spec = dataclasses.replace(spec, dt=dt).resolved()
    res = maps.compute_map(spec, "ndo_smc", progress=False)
    wall = time.perf_counter() - t0
    status = np.asarray(res.status)[0].reshape(a["grid"], a["grid"])  # (ny, nx), x fastest as W.map_ics
    np.save(Path(a["work"]) / f"map_dt_{a['label']}.npy", status)
    t1 = time.perf_counter()
    maps.compute_map(spec, "ndo_smc", progress=False)
    return {"devices": jax.device_count(), "dt": dt, "time_to_map_s": wall, "second_run_s": time.perf_counter() - t1,
            "stabilized_fraction": float(np.mean(status == 0)), "label": a["label"]}


def task_fine_labels(a):
    """Map labels of RK4 at dt = 1e-5 (numba, all cores) on every ``stride``-th point of each axis."""
    from benchmarks import numba_ref, numpy_ref

    ctrl, plant = W.paper_setup()
    c = numpy_ref.constants(ctrl, plant, W.config(a["t_final"]))
    zs = W.map_ics(a["grid"], a["stride"])
    t0 = time.perf_counter()
    st, _, _ = numba_ref.run(c, zs, 1.0, W.FINE_DT, int(round(a["t_final"] / W.FINE_DT)), early_exit=True)
    n = a["grid"] // a["stride"] if a["grid"] % a["stride"] == 0 else len(np.arange(0, a["grid"], a["stride"]))
    np.save(Path(a["work"]) / "fine_labels.npy", st.reshape(n, n))
    return {"points": len(zs), "wall_s": time.perf_counter() - t0, "stride": a["stride"], "threads": numba_ref.threads()}

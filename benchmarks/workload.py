"""Workloads and timing helpers shared by the benchmark tasks.

The default map workload is the one of ``furuta-jax map`` with its defaults: the NDO-SMC
with the paper's printed gains, the paper's varied plant, disturbances on, a 10 s
horizon, a 128 x 128 grid over phi1(0) in [-pi, pi] (x) and phi2(0) in [-pi/2, pi/2] (y),
the other initial states 0. It is rebuilt here from ``furuta_jax`` itself (not from
``furuta_jax.maps``) so the benchmark measures the simulator.
"""

from __future__ import annotations

import math
import resource
import statistics
import time
from typing import Any, Callable

import numpy as np

MAP_GRID = 128
MAP_T = 10.0
TABLE_T = 20.0
REFERENCE_DT = 5e-5  # the plain-RK4 step the printed gains need
FINE_DT = 1e-5  # the fine reference of the accuracy figures
FAST_DT = 1e-3


def paper_setup():
    """(NDO-SMC with the printed gains, the paper's varied plant)."""
    import furuta_jax as fj

    return fj.NdoSmc.paper(), fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)


def config(t_final: float, solver: str = "lawson_rk4", dt: float = FAST_DT, **kw):
    from furuta_jax import SimConfig

    return SimConfig(t_final=float(t_final), dt=float(dt), solver=solver, **kw).validate()


def map_axes(grid: int = MAP_GRID):
    return np.linspace(-math.pi, math.pi, grid), np.linspace(-math.pi / 2, math.pi / 2, grid)


def map_ics(grid: int = MAP_GRID, stride: int = 1) -> np.ndarray:
    """Initial states of the map grid, row-major over (phi2 index, phi1 index): (n, 4).

    ``stride`` keeps every stride-th point of each axis (a sub-grid of the same map).
    """
    x, y = map_axes(grid)
    X, Y = np.meshgrid(x[::stride], y[::stride])
    z = np.zeros((X.size, 4))
    z[:, 0], z[:, 2] = X.ravel(), Y.ravel()
    return z


def throughput_ics(n: int, seed: int = 0) -> np.ndarray:
    """n initial states inside the stability region (all trajectories stay alive over
    the short timing horizons, so every implementation does the same work)."""
    rng = np.random.default_rng(seed)
    z = np.zeros((n, 4))
    z[:, 0] = rng.uniform(-math.pi, math.pi, n)
    z[:, 2] = rng.uniform(-1.0, 1.0, n)
    return z


def tuning_ics(n: int, seed: int = 0) -> np.ndarray:
    """n rollouts for the gradient benchmark: IC-(1) and random ICs around it."""
    import furuta_jax as fj

    rng = np.random.default_rng(seed)
    z = np.zeros((n, 4))
    z[:, 0] = rng.uniform(-1.5, 1.5, n)
    z[:, 2] = rng.uniform(-0.6, 0.6, n)
    z[0] = fj.paper.IC1
    return z


def default_block() -> int | None:
    """Trajectories per vmapped block inside a device: 1024 on CPU (the working set stays in
    cache), ``None`` (the device's whole share in one vmap) on a GPU or TPU."""
    import jax

    return 1024 if jax.default_backend() == "cpu" else None


def device_info() -> dict:
    """The platform, kind and number of the JAX devices the task ran on."""
    import jax

    devices = jax.devices()
    return {"platform": devices[0].platform, "kind": devices[0].device_kind, "count": len(devices)}


def batched_function(controller, plant, cfg, n_devices: int, block: int | None = None):
    """jit(shard_map(vmap(rollout))) over the first n_devices devices.

    Returns f(z0 (N, 4), enabled (N,)) -> (status (N,), metrics (N, 2, 4)); N must be a
    multiple of n_devices. ``block``: trajectories per vmapped block inside a device
    (``lax.map`` over blocks keeps the working set in cache).
    """
    import jax
    from jax.sharding import PartitionSpec as P

    from furuta_jax import rollout

    mesh = jax.make_mesh((n_devices,), ("batch",), devices=jax.devices()[:n_devices])

    def one(ctrl, prm, z, e):
        r = rollout(ctrl, prm, z, cfg, disturbance_scale=e)
        return r.status, r.metrics

    def local(ctrl, prm, z0, en):
        f = lambda a: one(ctrl, prm, *a)  # noqa: E731
        if block and z0.shape[0] > block and z0.shape[0] % block == 0:
            return jax.lax.map(f, (z0, en), batch_size=block)
        return jax.vmap(f)((z0, en))

    from jax.sharding import NamedSharding

    sharded = jax.shard_map(local, mesh=mesh, in_specs=(P(), P(), P("batch"), P("batch")), out_specs=P("batch"), check_vma=False)
    # Controller and plant go in as flat leaves (lowering the FurutaParams dataclass itself
    # trips its construction-time validation on abstract values).
    (cl, ct), (pl, pt) = jax.tree_util.tree_flatten(controller), jax.tree_util.tree_flatten(plant)
    unflat = jax.tree_util.tree_unflatten
    jitted = jax.jit(lambda cl, pl, z0, en: sharded(unflat(ct, cl), unflat(pt, pl), z0, en))
    batch, replicated = NamedSharding(mesh, P("batch")), NamedSharding(mesh, P())
    ctrl, prm = jax.device_put((cl, pl), replicated)

    def call(z0, en):
        return jitted(ctrl, prm, jax.device_put(z0, batch), jax.device_put(en, batch))

    call.args = lambda z0, en: (ctrl, prm, jax.device_put(z0, batch), jax.device_put(en, batch))
    call.lower = lambda z0, en: jitted.lower(*call.args(z0, en))  # then .compile()(*call.args(z0, en))
    return call


def stats(samples) -> dict[str, float]:
    s = [float(v) for v in samples]
    return {"median": statistics.median(s), "min": min(s), "max": max(s), "n": len(s)}


def timed(fn: Callable[[], Any], reps: int) -> dict[str, float]:
    """Wall-clock seconds of ``reps`` calls of fn (which must block until done)."""
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return stats(out)


def least_times(fn: Callable[[], Any], reps: int) -> tuple[float, float]:
    """(least wall seconds, least CPU seconds of the process) of ``reps`` calls of fn: on a shared
    machine the CPU time is the figure that the other jobs inflate least."""
    walls, cpus = [], []
    for _ in range(reps):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus)


def block(x):
    import jax

    return jax.block_until_ready(x)


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def load_average() -> list[float]:
    try:
        import os

        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return []


def steps_for(n: int, per_traj_step_s: float, target_s: float, lo: int = 50, hi: int = 5000) -> int:
    overhead = 10e-6  # per step, small batches
    return int(min(hi, max(lo, round(target_s / (n * per_traj_step_s + overhead)))))


# ----------------------------------------------------------------------------- forward throughput


def rate_row(impl, solver, dt, dtype, n, ndev, steps, t, **extra):
    med = t["median"]
    return {"impl": impl, "solver": solver, "dt": dt, "dtype": dtype, "n": n, "devices": ndev, "steps": steps,
            "time_s": t, "ns_per_traj_step": {k: t[k] / (n * steps) * 1e9 for k in ("median", "min", "max")},
            "traj_sim_s_per_s": n * steps * dt / med, **extra}

"""The scale figures on whatever accelerator JAX sees, in one command (under 8 minutes on one GPU).

    python -m benchmarks.gpu                          # writes benchmarks/results_device_<platform>.json
    python -m benchmarks.gpu --out $OUT/gpu.json      # elsewhere
    python -m benchmarks.gpu --tiny --out /tmp/x.json # the plumbing on a CPU in seconds (tests)

Three parts, each timed with its compilation apart: the cost per trajectory-step of the batched
step (``rollout_batch``, Lawson RK4 at dt = 1e-3 s, initial states that stay alive) at N = 1e3 ..
1e6; the 1024 x 1024 map of ``furuta-jax map --grid 1024`` (10 s, the step-size rule's dt,
``furuta_jax.maps.compute_map`` on all devices); one tuning step (``tuning.objective.value_and_grad``
of 64 cases x 20 s, with the forward pass next to it). A part that would start after the time
budget is recorded as skipped. ``python -m benchmarks.report`` puts the file's rows next to the
CPU's in BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FULL = {"sizes": [1000, 10_000, 100_000, 1_000_000], "steps": 200, "grid": 1024, "map_t": 10.0,
        "cases": 64, "tune_t": 20.0, "reps": 3, "budget_s": 420.0}
TINY = {"sizes": [8], "steps": 20, "grid": 8, "map_t": 0.2, "cases": 2, "tune_t": 0.1, "reps": 1, "budget_s": 300.0}


def _timed(fn, reps: int) -> dict:
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return {"min": min(out), "max": max(out), "n": len(out)}


def per_step(sizes, steps: int, reps: int) -> list[dict]:
    """ns per trajectory-step of the jitted batched rollout at each N (first call = compile + run)."""
    import jax
    import jax.numpy as jnp

    import furuta_jax as fj
    from benchmarks import workload as W

    ctrl, plant = W.paper_setup()
    cfg = W.config(steps * W.FAST_DT)
    f = jax.jit(lambda z: fj.rollout_batch(ctrl, plant, z, cfg).status)
    rows = []
    for n in sizes:
        z = jnp.asarray(W.throughput_ics(n))
        t0 = time.perf_counter()
        f(z).block_until_ready()
        first = time.perf_counter() - t0
        t = _timed(lambda: f(z).block_until_ready(), reps)
        rows.append({"n": n, "steps": steps, "first_call_s": first, "time_s": t,
                     "ns_per_traj_step": t["min"] / (n * steps) * 1e9})
    return rows


def big_map(grid: int, t_final: float) -> dict:
    """``furuta-jax map --grid N`` (NDO-SMC, defaults otherwise) computed on all devices, nothing written."""
    from furuta_jax import maps
    from furuta_jax.status import STABILIZED

    spec = maps.MapSpec(grid=grid, t_final=t_final)
    t0 = time.perf_counter()
    r = maps.compute_map(spec, "ndo_smc", progress=False)
    wall = time.perf_counter() - t0
    import numpy as np

    return {"grid": grid, "points": int(r.status.size), "t_final": t_final, "dt": r.spec.dt, "wall_s": wall,
            "compute_s": r.compute_s, "us_per_point": wall / r.status.size * 1e6,
            "stabilized": float(np.mean(r.status == STABILIZED)), "devices": r.n_devices,
            "chunk_points": r.spec.chunk_points()}


def tuning_step(cases: int, t_final: float, reps: int) -> dict:
    """One reverse-mode tuning step (value and gradient) of ``cases`` x ``t_final`` next to its forward pass."""
    import numpy as np

    import furuta_jax as fj
    from benchmarks import workload as W
    from furuta_jax.model import paper
    from furuta_jax.tuning import objective as obj
    from furuta_jax.tuning.parametrization import Parametrization, gains_of, to_unconstrained

    param = Parametrization.create("ndo_smc", K_start=paper.K)
    ctrl, plant = W.paper_setup()
    z0 = W.tuning_ics(cases)
    problem = obj.make_problem(ctrl, plant, z0, np.ones(cases), fj.SimConfig.fast(t_final=t_final))
    theta = to_unconstrained(gains_of(ctrl), param)
    out = {"cases": cases, "t_final": t_final}
    for name, fn in (("forward", lambda: obj.objective_value(theta, problem, param)[0]),
                     ("value_and_grad", lambda: obj.value_and_grad(theta, problem, param)[1])):
        t0 = time.perf_counter()
        fn().block_until_ready()
        out[f"{name}_first_call_s"] = time.perf_counter() - t0
        out[f"{name}_s"] = _timed(lambda: fn().block_until_ready(), reps)
    out["ratio"] = out["value_and_grad_s"]["min"] / out["forward_s"]["min"]
    return out


def run(plan: dict, log=lambda m: None) -> dict:
    """The three parts of ``plan`` (:data:`FULL` or :data:`TINY`) and the device they ran on."""
    import jax

    jax.config.update("jax_enable_x64", True)
    d = jax.devices()
    result = {"meta": {"started": time.strftime("%Y-%m-%d %H:%M:%S"), "platform": d[0].platform,
                       "device_kind": d[0].device_kind, "device_count": len(d), "jax": jax.__version__,
                       "load_average_start": list(os.getloadavg()), "plan": plan}}
    t_start = time.perf_counter()
    parts = (("per_step", lambda: per_step(plan["sizes"], plan["steps"], plan["reps"])),
             ("map", lambda: big_map(plan["grid"], plan["map_t"])),
             ("tuning_step", lambda: tuning_step(plan["cases"], plan["tune_t"], plan["reps"])))
    for name, fn in parts:
        elapsed = time.perf_counter() - t_start
        if elapsed > plan["budget_s"]:
            result[name] = {"skipped": f"time budget ({plan['budget_s']:.0f} s) spent after {elapsed:.0f} s"}
            continue
        log(f"[{elapsed:5.0f} s] {name} ...")
        try:
            result[name] = fn()
        except Exception as e:  # one failed part does not lose the others
            result[name] = {"error": f"{type(e).__name__}: {e}"[:2000]}
    result["meta"]["wall_s"] = time.perf_counter() - t_start
    result["meta"]["load_average_end"] = list(os.getloadavg())
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=None,
                    help="JSON file to write (default: benchmarks/results_device_<platform>.json)")
    ap.add_argument("--tiny", action="store_true", help="tiny sizes: checks the plumbing in seconds, on any device")
    opts = ap.parse_args(argv)
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    result = run(TINY if opts.tiny else FULL, log)
    out = opts.out or ROOT / "benchmarks" / f"results_device_{result['meta']['platform']}.json"
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(result, indent=1) + "\n")
    os.replace(tmp, out)
    log(f"wrote {out} ({result['meta']['wall_s']:.0f} s)")
    failed = [k for k in ("per_step", "map", "tuning_step") if "error" in result.get(k, {})]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark of ``furuta-jax map``: the default 128 x 128 NDO-SMC map over a 10 s horizon.

Measures, on this machine:

1. the full default map (``MapSpec()``: NDO-SMC, the paper's varied plant, disturbances
   on, 10 s, Lawson RK4 at dt = 1e-3 s, 128 x 128 points, all devices): wall time including
   compilation and writing, the compile-free rate (chunks after the first) and the
   stabilized fraction;
2. ``--sweep``: the compile-free rate against the chunk size on one device;
3. ``devices``: the rate on 1 and 2 forced CPU host devices (subprocesses with
   ``XLA_FLAGS=--xla_force_host_platform_device_count=N``) on a subset of the grid;
4. ``full2``: the full default map again with the CPU split into one JAX device per core
   (``JAX_NUM_CPU_DEVICES``, a subprocess), i.e. sharded with ``shard_map`` over all cores.

Writes ``experiments/results/map_benchmark.json`` and the figure
``docs/img/map_benchmark.png``. The 1-minute load average before and after each part is
recorded: on a shared machine other processes change the numbers.

    python -m experiments.map_benchmark                      # all parts (~15 min on 2 cores)
    python -m experiments.map_benchmark --parts full --grid 32  # quick check
    python -m experiments.map_benchmark --parts full2           # one part, merged into the JSON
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
SWEEP_CHUNKS = (128, 256, 512, 1024, 2048)
PARTS = ("full", "sweep", "devices", "full2")

_CHILD = r"""
import json, sys, time
import jax
from furuta_jax import maps
n_pts, chunk = int(sys.argv[1]), int(sys.argv[2])
spec = maps.MapSpec(grid=(n_pts // 16, 16), chunk_size=chunk)
marks = []
r = maps.compute_map(spec, "ndo_smc", progress=False, on_chunk=lambda i, n: marks.append(time.perf_counter()))
per = spec.resolved().chunk_points()
steady = (n_pts - per) / (marks[-1] - marks[0]) if len(marks) > 1 else None
print(json.dumps({"devices": jax.device_count(), "points": n_pts, "chunk_size": chunk, "wall_s": r.wall_s,
                  "steady_points_per_s": steady, "stabilized_fraction": float((r.status == 0).mean())}))
"""


def _steady_rate(marks: list[float], chunk_points: int, n_points: int) -> float | None:
    """Points/s over the chunks after the first (which includes the compilation)."""
    if len(marks) < 2:
        return None
    return (n_points - chunk_points) / (marks[-1] - marks[0])


def full_map(grid: int, log) -> dict:
    from furuta_jax import maps

    spec = maps.MapSpec(grid=grid).resolved()
    marks: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = maps.run_map(tmp, spec, progress=True, log=log, on_chunk=lambda i, n: marks.append(time.perf_counter()))
        wall = time.perf_counter() - t0
    n = grid * grid
    per = spec.chunk_points()
    first_chunk_s = marks[0] - t0 if marks else None
    steady = _steady_rate(marks, per, n)
    s = summary["controllers"]["ndo_smc"]
    return {
        "grid": [grid, grid], "points": n, "t_final_s": spec.t_final, "dt_s": spec.dt, "solver": spec.solver,
        "steps_per_point": int(round(spec.t_final / spec.dt)), "chunk_size": spec.chunk_size, "devices": s["devices"],
        "wall_s": round(wall, 2), "points_per_s": round(n / wall, 2),
        "steady_points_per_s": None if steady is None else round(steady, 2),
        "first_chunk_s_incl_compile": None if first_chunk_s is None else round(first_chunk_s, 2),
        "estimated_compile_s": None if (steady is None or first_chunk_s is None) else round(first_chunk_s - per / steady, 2),
        "stabilized_fraction": s["stabilized_fraction"], "pendulum_balanced_fraction": s["pendulum_balanced_fraction"],
        "counts": s["counts"], "edge": s.get("edge"),
    }


def chunk_sweep(log) -> list[dict]:
    from furuta_jax import maps

    out = []
    for c in SWEEP_CHUNKS:
        n = 3 * c
        spec = maps.MapSpec(grid=(n // 8, 8), chunk_size=c).resolved()
        marks: list[float] = []
        t0 = time.perf_counter()
        maps.compute_map(spec, "ndo_smc", progress=False, on_chunk=lambda i, k: marks.append(time.perf_counter()))
        rate = _steady_rate(marks, c, n)
        out.append({"chunk_size": c, "points": n, "steady_points_per_s": round(rate, 2),
                    "first_chunk_s_incl_compile": round(marks[0] - t0, 2)})
        log(f"chunk {c}: {rate:.1f} points/s (compile-free)")
    return out


def device_runs(n_points: int, log) -> list[dict]:
    out = []
    for d in (1, 2):
        env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={d}", "JAX_PLATFORMS": "cpu"}
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(n_points), str(512 * d)], env=env, cwd=ROOT,
                              capture_output=True, text=True, timeout=3600)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr[-2000:])
        rec = json.loads(proc.stdout.strip().splitlines()[-1])
        out.append(rec)
        log(f"{d} CPU device(s): {rec['steady_points_per_s']:.1f} points/s (compile-free), wall {rec['wall_s']:.1f} s")
    return out


def full_map_all_cores(grid: int, log) -> dict:
    n = os.cpu_count() or 1
    env = {**os.environ, "JAX_NUM_CPU_DEVICES": str(n), "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-m", "experiments.map_benchmark", "--child-full", "--grid", str(grid)], env=env,
                          cwd=ROOT, capture_output=True, text=True, timeout=7200)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    log(f"full map on {rec['devices']} CPU devices: {rec['wall_s']:.1f} s, {rec['points_per_s']:.1f} points/s")
    return rec


def figure(result: dict, path: Path) -> None:
    from furuta_jax.output.figure import save_figure, subplots

    sweep, devices = result.get("chunk_sweep"), result.get("device_runs")
    fulls = [r for r in (result.get("full_map"), result.get("full_map_all_cores")) if r]
    panels = bool(fulls) + bool(sweep) + bool(devices)
    fig, axes = subplots(1, panels, figsize=(4.8 * panels, 3.9), squeeze=False)
    axes = list(axes[0])
    if fulls:
        ax = axes.pop(0)
        for i, full in enumerate(fulls):
            compile_s = full["estimated_compile_s"] or 0.0
            ax.barh([i], [compile_s], color="C1", label="compile (est.)" if i == 0 else None)
            ax.barh([i], [full["wall_s"] - compile_s], left=[compile_s], color="C0", label="simulation" if i == 0 else None)
            ax.text(full["wall_s"], i, f" {full['wall_s']:.0f} s\n {full['points_per_s']:.0f} pts/s", va="center", fontsize=8)
        ax.set_yticks(range(len(fulls)), [f"{f['devices']} CPU device(s)" for f in fulls])
        ax.set_xlabel("wall time (s)")
        ax.set_xlim(0, max(f["wall_s"] for f in fulls) * 1.35)
        full = fulls[0]
        ax.set_title(f"default {full['grid'][0]} x {full['grid'][1]} NDO-SMC map, {full['t_final_s']:g} s\n"
                     f"({full['steps_per_point']} {full['solver']} steps per point)", fontsize=9)
        ax.axvline(120, color="k", ls=":", lw=1)
        ax.text(120, -0.5, " 2 min", fontsize=8, va="bottom")
        ax.legend(fontsize=8, loc="upper right")
    if sweep:
        ax = axes.pop(0)
        ax.plot([s["chunk_size"] for s in sweep], [s["steady_points_per_s"] for s in sweep], "o-")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("chunk size (simulations)")
        ax.set_ylabel("points/s (compile-free)")
        ax.set_title("throughput vs chunk size, 1 device\n(one run each on a shared machine: noisy)", fontsize=9)
        ax.grid(alpha=0.3)
    if devices:
        ax = axes.pop(0)
        ax.bar([str(d["devices"]) for d in devices], [d["steady_points_per_s"] for d in devices], color="C2")
        ax.set_xlabel("forced CPU host devices (shard_map)")
        ax.set_ylabel("points/s (compile-free)")
        ax.set_title(f"sharding on {result['machine']['cpu_count']} CPU cores, {devices[0]['points']} points", fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    m = result["machine"]
    loads = [v for r in m["loadavg"] for v in r[:2]] or [float("nan")]
    fig.suptitle(f"furuta-jax map benchmark on {m['cpu_count']} shared CPU cores (1-min load average "
                 f"{min(loads):.1f}-{max(loads):.1f} around the runs)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grid", type=int, default=128)
    ap.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated subset of {','.join(PARTS)} "
                    "(results of other parts already in --out are kept)")
    ap.add_argument("--child-full", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--device-points", type=int, default=4096, help="grid points of the device runs")
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "map_benchmark.json"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "img" / "map_benchmark.png"))
    args = ap.parse_args(argv)

    import jax

    from furuta_jax.output.io import write_json

    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    if args.child_full:
        print(json.dumps(full_map(args.grid, log)))
        return 0
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    bad = sorted(set(parts) - set(PARTS))
    if bad:
        ap.error(f"--parts: unknown part(s) {bad}; allowed: {list(PARTS)}")
    out = Path(args.out)
    result = json.loads(out.read_text()) if out.exists() else {}
    result["machine"] = {"cpu_count": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
                         "jax": jax.__version__, "devices": [str(d) for d in jax.devices()],
                         "loadavg": result.get("machine", {}).get("loadavg", [])}
    runs = {"full": ("full_map", lambda: full_map(args.grid, log)), "sweep": ("chunk_sweep", lambda: chunk_sweep(log)),
            "devices": ("device_runs", lambda: device_runs(args.device_points, log)),
            "full2": ("full_map_all_cores", lambda: full_map_all_cores(args.grid, log))}
    for part in parts:
        key, run = runs[part]
        before = os.getloadavg()
        t0 = time.perf_counter()
        result[key] = run()
        result.setdefault("part_wall_s", {})[key] = round(time.perf_counter() - t0, 1)
        result["machine"]["loadavg"] = [r for r in result["machine"]["loadavg"] if r[2] != key]
        result["machine"]["loadavg"] += [[round(before[0], 2), round(os.getloadavg()[0], 2), key]]
        if part == "full":
            log(f"full map: {result[key]['wall_s']:.1f} s, {result[key]['points_per_s']:.1f} points/s")
    write_json(out, result)
    figure(result, Path(args.figure))
    log(f"wrote {args.out} and {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A million initial states on this machine: ``furuta-jax map --grid N`` for N = 1024, 32, 128, 512.

    python -m benchmarks.scale WORK_DIR            # writes benchmarks/results_scale.json as it goes
    python -m benchmarks.scale WORK_DIR --grids 32,128

Each map is the command as a user runs it (NDO-SMC, 10 s, the step-size rule's dt, all cores),
in a fresh process under ``/usr/bin/time -v`` (wall time, peak resident memory). The 1024 x 1024
map is stopped with Ctrl-C (SIGINT) once half its batches are saved and finished with
``--resume``; its labels on the 1/64 sub-grid (every 8th point of each axis) are compared with
the C brute force (``benchmarks/c_ref``, RK4 at dt = 5e-5 s, SIMD lanes, early stop). The load
average is recorded before and after every run: the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results_scale.json"


def _timed_command(args, log_path: Path, stop=None) -> dict:
    """Run ``furuta-jax args`` under /usr/bin/time -v; ``stop()`` polled every 2 s: True sends SIGINT."""
    cmd = ["/usr/bin/time", "-v", sys.executable, "-m", "furuta_jax.cli", *args]
    load0 = list(os.getloadavg())
    t0 = time.perf_counter()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
        interrupted = False
        while proc.poll() is None:
            time.sleep(2)
            if stop is not None and not interrupted and stop():
                for child in _children(proc.pid):
                    os.kill(child, signal.SIGINT)
                interrupted = True
    wall = time.perf_counter() - t0
    return {"args": args, "returncode": proc.returncode, "wall_s": wall, "interrupted": interrupted,
            **_usage(log_path), "load_start": load0, "load_end": list(os.getloadavg())}


def _usage(log_path: Path) -> dict:
    """Peak resident memory (MB) and CPU seconds (user + system) from /usr/bin/time -v's report."""
    text = log_path.read_text()
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", text)
    cpu = [float(v) for v in re.findall(r"(?:User|System) time \(seconds\): ([0-9.]+)", text)]
    return {"peak_rss_mb": int(rss.group(1)) / 1024 if rss else None, "cpu_s": sum(cpu) if cpu else None}


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def _map_args(grid: int, folder: Path) -> list[str]:
    return ["map", "--grid", str(grid), "--controller", "ndo_smc", "--out", str(folder), "--no-progress"]


def _summary(folder: Path) -> dict:
    s = json.loads((folder / "summary.json").read_text())
    return {"stabilized_fraction": s["stabilized_fraction"]["ndo_smc"], "config": s["config"]}


def c_agreement(folder: Path, stride: int = 8) -> dict:
    """Labels of the map at every ``stride``-th point of each axis against the C brute force."""
    import numpy as np

    from benchmarks import c_ref, numpy_ref
    from benchmarks import workload as W
    from furuta_jax.maps import MapSpec
    from furuta_jax.maps.store import load_map

    m = load_map(folder / "ndo_smc" / "map.npz")
    grid = int(round(np.sqrt(m["status"].size)))
    status = np.asarray(m["status"]).reshape(grid, grid)[::stride, ::stride]
    ics = np.asarray(m["ics"]).reshape(grid, grid, 4)[::stride, ::stride].reshape(-1, 4)
    spec = MapSpec(grid=grid).validate()
    c = numpy_ref.constants(spec.build_controller("ndo_smc"), spec.plant(), spec.sim_config())
    n_steps = int(round(spec.t_final / W.REFERENCE_DT))
    load0 = list(os.getloadavg())
    res = c_ref.run(c, ics, 1.0, W.REFERENCE_DT, n_steps, early_exit=True, solver="rk4", simd=True)
    ref = res.status.reshape(status.shape)
    return {"stride": stride, "points": int(ref.size), "equal_fraction": float(np.mean(ref == status)),
            "differ": int(np.sum(ref != status)), "c_solver": "rk4", "c_dt": W.REFERENCE_DT, "c_process_s": res.process_s,
            "c_loop_s": res.compute_s, "c_threads": res.threads, "load_start": load0, "load_end": list(os.getloadavg())}


def _per_point(row: dict) -> None:
    row["us_per_point"] = row["wall_s"] / row["points"] * 1e6
    if row.get("cpu_s"):
        row["cpu_us_per_point"] = row["cpu_s"] / row["points"] * 1e6


def reparse(results: dict, work: Path) -> None:
    """Fill the CPU seconds of stored rows from the /usr/bin/time reports kept in ``work``."""
    for key, row in results.get("maps", {}).items():
        if "first" in row:
            for part, name in (("first", "grid1024_first.log"), ("resume", "grid1024_resume.log")):
                if (work / name).exists() and part in row:
                    row[part].update(_usage(work / name))
            row["cpu_s"] = sum(row[p].get("cpu_s") or 0 for p in ("first", "resume") if p in row)
        elif (work / f"grid{key}.log").exists():
            row.update(_usage(work / f"grid{key}.log"))
        _per_point(row)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("work", type=Path, help="folder for the maps (large: ~100 MB for 1024 x 1024)")
    ap.add_argument("--grids", default="1024,32,128,512", help="grid sizes, in the order run (default: 1024,32,128,512)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="results JSON (default: benchmarks/results_scale.json)")
    ap.add_argument("--reparse", action="store_true", help="only fill the CPU seconds of stored rows from the logs in WORK_DIR")
    opts = ap.parse_args(argv)
    opts.work.mkdir(parents=True, exist_ok=True)
    if opts.reparse:
        results = json.loads(opts.out.read_text())
        reparse(results, opts.work)
        opts.out.write_text(json.dumps(results, indent=1) + "\n")
        return 0
    results = json.loads(opts.out.read_text()) if opts.out.exists() else {}
    from benchmarks.runner import cpu_name

    results.setdefault("meta", {}).update(cpu_count=os.cpu_count(), cpu=cpu_name())
    results.setdefault("maps", {})

    def save():  # this run's keys only: another benchmark may store its own in the same file meanwhile
        stored = json.loads(opts.out.read_text()) if opts.out.exists() else {}
        stored.update({k: results[k] for k in ("meta", "maps", "c_agreement") if k in results})
        tmp = opts.out.with_name(opts.out.name + ".tmp")
        tmp.write_text(json.dumps(stored, indent=1) + "\n")
        os.replace(tmp, opts.out)

    for grid in (int(g) for g in opts.grids.split(",")):
        folder = opts.work / f"grid{grid}"
        print(f"{time.strftime('%H:%M:%S')} grid {grid} ...", file=sys.stderr, flush=True)
        row = {"grid": grid, "points": grid * grid, "started": time.strftime("%Y-%m-%d %H:%M:%S")}
        if grid == 1024:
            chunks = folder / "ndo_smc" / "chunks"
            total = None

            def half_done():
                nonlocal total
                meta = chunks / "meta.json"
                if total is None and meta.exists():
                    try:
                        total = json.loads(meta.read_text()).get("n_chunks")
                    except (ValueError, OSError):
                        return False
                return bool(total) and len(list(chunks.glob("chunk_*.npz"))) >= total // 2

            first = _timed_command(_map_args(grid, folder), opts.work / "grid1024_first.log", stop=half_done)
            first["chunks_saved"] = len(list(chunks.glob("chunk_*.npz")))
            first["chunks_total"] = total
            row["first"] = first
            results["maps"][str(grid)] = row
            save()
            row["resume"] = _timed_command([*_map_args(grid, folder), "--resume"], opts.work / "grid1024_resume.log")
            row["wall_s"] = first["wall_s"] + row["resume"]["wall_s"]
            row["peak_rss_mb"] = max(first["peak_rss_mb"] or 0, row["resume"]["peak_rss_mb"] or 0)
            row["cpu_s"] = (first["cpu_s"] or 0) + (row["resume"]["cpu_s"] or 0)
        else:
            run = _timed_command(_map_args(grid, folder), opts.work / f"grid{grid}.log")
            row.update(run)
        if (folder / "summary.json").exists():
            row.update(_summary(folder))
        _per_point(row)
        results["maps"][str(grid)] = row
        save()
        if grid == 1024 and (folder / "ndo_smc" / "map.npz").exists():
            print(f"{time.strftime('%H:%M:%S')} C brute force on the 1/64 sub-grid ...", file=sys.stderr, flush=True)
            results["c_agreement"] = c_agreement(folder)
            save()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Time ``furuta-jax reproduce`` from a cold start and compare it with the RK4 reference.

    python -m experiments.reproduce_timing [--reference] [--out experiments/results/reproduce_timing.json]

Runs the command in a fresh process with the persistent compilation cache off
(``FURUTA_JAX_CACHE_DIR=``), so compilation is included, and records its wall time, the CPU
time of the process (user + sys) and the load average before and after (the machine may be
shared). With ``--reference`` it also runs ``reproduce --reference`` (RK4 at 5e-5 s for every
run) and reports the largest relative difference of every Table 1, budget, sensitivity and
J2 index of the fast default from it, and whether every status agrees. With ``--warm`` it
also times a second run whose compiled programs come from the persistent cache.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _run(out: Path, *flags: str, cache: str = "") -> dict:
    env = {**os.environ, "FURUTA_JAX_CACHE_DIR": cache}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "furuta_jax.cli", "reproduce", "--out", str(out), "--no-progress", *flags],
                   env=env, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"flags": list(flags), "cache": "warm" if cache else "off", "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "load_before": load0,
            "load_after": os.getloadavg()}


def _tables(out: Path) -> dict:
    """Every (table, row) -> (status, {index: value}) of a reproduce folder."""
    rows = {}
    for stem in ("table1", "table1_budget"):
        path = out / f"{stem}.json"
        if path.exists():
            for r in json.loads(path.read_text())["rows"]:
                rows[(stem, r["controller"], r["ic"])] = (r["status"], _indices(r))
    path = out / "sensitivity.json"
    if path.exists():
        sens = json.loads(path.read_text())
        for r in sens["interpretation"]:
            rows[("sensitivity", r["assignment"], r["compensation"], r["Omega"], r["ic"])] = (r["status"], _indices(r))
        for r in sens["J2"]:
            rows[("J2", r["J2_ratio"], r["ic"])] = (r["status"], _indices(r))
    return rows


def _indices(r) -> dict:
    return {f"{a} {n}": v for a in ("phi1", "phi2") for n, v in r[a].items()}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", action="store_true", help="also run reproduce --reference and compare")
    parser.add_argument("--warm", action="store_true",
                        help="also time a second run with a persistent compilation cache filled by a first one")
    parser.add_argument("--out", default="experiments/results/reproduce_timing.json", help="result JSON")
    args = parser.parse_args(argv)
    result = {"nproc": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        fast = Path(tmp) / "fast"
        result["fast"] = _run(fast)
        print(json.dumps(result["fast"]), flush=True)
        if args.warm:
            cache = str(Path(tmp) / "xla-cache")
            _run(Path(tmp) / "fill", cache=cache)
            result["warm"] = _run(Path(tmp) / "warm", cache=cache)
            print(json.dumps(result["warm"]), flush=True)
        if args.reference:
            ref = Path(tmp) / "reference"
            result["reference"] = _run(ref, "--reference")
            print(json.dumps(result["reference"]), flush=True)
            a, b = _tables(fast), _tables(ref)
            worst, status = {}, []
            for key in sorted(set(a) & set(b), key=str):
                (sa, va), (sb, vb) = a[key], b[key]
                if sa != sb:
                    status.append([*map(str, key), sa, sb])
                if sa == sb == "stabilized":
                    rel = max((abs(va[k] / vb[k] - 1) for k in vb if k in va and vb[k]), default=0.0)
                    group = f"{key[0]} {key[1]}" if key[0].startswith("table") else f"{key[0]} {key[2]}" if key[0] == "sensitivity" else key[0]
                    worst[group] = max(worst.get(group, 0.0), rel)
            result["compared_rows"] = len(set(a) & set(b))
            result["max_rel_diff_stabilized"] = worst
            result["status_differences"] = status
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

"""The start-up table alone, before and after side by side: a 32 x 32 map end to end from a fresh
process (empty and warm compilation cache) for this checkout and for ``BEFORE_COMMIT``, in the
same rounds, next to the C brute force on the same points (``benchmarks.tasks_startup``).

    python -m benchmarks.startup              # replaces the startup task in results_latency.json, rewrites BENCHMARKS.md
    python -m benchmarks.startup --no-write   # print the start-up section only

The other tasks of ``benchmarks/results_latency.json`` are kept as they are (their own run).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import report
from benchmarks.runner import cpu_name, run_task

BEFORE_COMMIT = "9af54d4a8e04cb7d14603c501af4087203e8a36e"
"""main before the small map's quick program form and the hidden remote-path module (the commit before
those: 12ba8d3, before the map's program was lowered first, the rule's Jacobian in NumPy and the exit
without teardown). It runs in this environment, so with the ``ml_dtypes`` this checkout's
``pyproject.toml`` allows."""


def export(commit: str, dest: Path) -> str:
    """``furuta_jax`` and ``tuning`` of ``commit`` under ``dest``."""
    import subprocess

    from benchmarks.runner import ROOT

    archive = subprocess.run(["git", "archive", commit, "furuta_jax", "tuning"], cwd=ROOT, capture_output=True,
                             check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return str(dest)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=3, help="rounds of every run (default: 3)")
    ap.add_argument("--no-write", action="store_true", help="print the start-up section instead of writing")
    opts = ap.parse_args(argv)
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    n_cores = os.cpu_count() or 1
    t_start = time.perf_counter()
    stored = report._load(report.LATENCY_RESULTS) or {"meta": {}, "tasks": []}
    with tempfile.TemporaryDirectory() as work, tempfile.TemporaryDirectory() as old:
        args = {"grid": 32, "reps": opts.reps, "threads": n_cores, "sizes": [1, 1024], "steps_n1": 100_000,
                "steps_batch": 2000, "work": work, "before_code": export(BEFORE_COMMIT, Path(old)),
                "before_commit": BEFORE_COMMIT, "step_costs": False}
        load_start = list(os.getloadavg())
        out = run_task("startup", 1, args, log)
    entry = {"task": "startup", "variant": "after", "devices": 1,
             "args": {k: v for k, v in args.items() if k not in ("work", "before_code")}, "result": out}
    entry["result"]["run"] = {"started_load_average": load_start, "cpu": cpu_name(), "cpu_count": n_cores}
    previous = next((t["result"] for t in stored["tasks"] if t["task"] == "startup"), {})
    if "step_costs" in previous:  # the C step's own costs are not part of start-up: kept from their run
        out["step_costs"] = previous["step_costs"]
        out["step_costs_from"] = previous.get("step_costs_from", f"the latency run of {stored['meta'].get('started')}")
    stored["tasks"] = [t for t in stored["tasks"] if t["task"] != "startup"] + [entry]
    if opts.no_write:
        from benchmarks import report_startup

        print("\n".join(report_startup.render(out, lambda *a: None)))
        return 0
    results = {**stored, "meta": {**stored.get("meta", {})}}
    wall = time.perf_counter() - t_start
    log(f"startup task done in {wall:.0f} s")
    report.LATENCY_RESULTS.write_text(json.dumps(results, indent=1) + "\n")
    report.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())

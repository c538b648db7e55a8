"""Benchmark record: wall time of each global-tuning experiment and of its steps, beside the load average.

    .venv/bin/python -m experiments.tune_timing

Reads the run folders of ``experiments/tune_global.py`` (unlimited, ``--u-max 2``) and
``experiments/tune_global_qube.py`` (``out/tune/<variant>/log.jsonl`` and ``tuned.json``) and the
search comparison (``experiments/results/search_compare_<7|11>.json``) and writes
experiments/results/tune_timing.json: per experiment the search wall time (compile included),
the first step (compile + one evaluation), the median of the other steps, the whole run (config.json
to tuned.json: classification, search and the report's evaluations), config.json to the stop (the
search's last record: case draws, classification and search), the steps, the rollouts, why it stopped, the load average at its start and end (the CPU is shared: the timings are upper
bounds), whether it met the goal of at most 180 s to its stopping rule on 2 cores, and where the run
records it the process CPU time of classification and search and half of it (the figure for an idle
2-core machine). An
experiment whose run folder is not on this machine keeps the record it has in the file.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
GOAL_S = 180.0
VARIANTS = ("tune_global", "tune_global_umax2", "tune_global_qube")
REPEATS = {"tune_global_umax2 (repeat, cold compile, lighter load)": ("timing_umax2", ROOT / "out" / "results_timing" / "tune_global_umax2_tuned.json")}
"""Timing repeats: ``python -m experiments.tune_global --u-max 2 --out out/tune/timing_umax2 --results out/results_timing``."""


def _steps(seconds):
    s = np.asarray(seconds, dtype=float)
    return float(np.median(np.diff(s))) if s.size > 1 else None


def _run_wall(folder: Path, last: str = "tuned.json") -> float | None:
    """Seconds from config.json to ``last`` (tuned.json: the whole run; log.jsonl: its last record, the stop)
    of a run folder (``None`` when a copy has reset the times)."""
    t = (folder / last).stat().st_mtime - (folder / "config.json").stat().st_mtime
    return round(t, 1) if t > 0 else None


def main(argv=None) -> int:
    from furuta_jax.output.io import write_json

    timing = RESULTS / "tune_timing.json"
    kept = json.loads(timing.read_text())["experiments"] if timing.exists() else {}
    out = {"goal_s": GOAL_S, "experiments": {}, "search_compare": []}
    runs = [(name, name, RESULTS / f"{name}_tuned.json") for name in VARIANTS]
    runs += [(label, folder, tuned) for label, (folder, tuned) in REPEATS.items()]
    for name, folder, tuned in runs:
        log = ROOT / "out" / "tune" / folder / "log.jsonl"
        if not log.exists() or not tuned.exists():
            if name in kept:  # measured where its run folder is: the record stays
                out["experiments"][name] = kept[name]
            continue
        recs = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
        search = json.loads(tuned.read_text())["history"].get("search", {})
        wall = recs[-1]["seconds"]
        out["experiments"][name] = {
            "search": search.get("search"), "stopped": search.get("stopped"), "steps": len(recs),
            "rollouts": recs[-1].get("rollouts"), "search_wall_s": wall, "first_step_s": recs[0]["seconds"],
            "median_step_s": _steps([r["seconds"] for r in recs]),
            # config.json is written first, tuned.json last: classification, search and the report's evaluations
            "run_wall_s": _run_wall(log.parent),
            # config.json to the search's last record: case draws, classification and search, compile included
            "to_stop_wall_s": _run_wall(log.parent, "log.jsonl"),
            "load_average_start": search.get("load_average_start"),
            "load_average_end": search.get("load_average_end"), "met_goal": bool(wall <= GOAL_S),
            # process CPU seconds (all threads) of the classification and the search, and half of it: the wall
            # time an idle 2-core machine would need if both cores were kept busy (a fairer figure at a high load)
            **({"cpu_s": search["cpu_seconds"], "cpu_s_over_2": round(search["cpu_seconds"] / 2, 1),
                "met_goal_cpu_over_2": bool(search["cpu_seconds"] / 2 <= GOAL_S)} if "cpu_seconds" in search else {})}
    for g in ("7", "11"):
        path = RESULTS / f"search_compare_{g}.json"
        if path.exists():
            for r in json.loads(path.read_text())["runs"]:
                out["search_compare"].append({
                    "gains": r["gains"], "space": r.get("space", "design"), "search": r["search"], "wall_s": r["wall_s"], "first_step_s": r["first_step_s"],
                    "median_step_s": _steps(r["curve"]["seconds"]), "steps": r["steps"], "rollouts": r["rollouts"],
                    "load_before": r["load_before"], "load_after": r["load_after"], "met_goal": bool(r["wall_s"] <= GOAL_S)})
    out["command"] = "python -m experiments.tune_timing"
    write_json(timing, out)
    for name, e in out["experiments"].items():
        print(f"{name}: {e['search_wall_s']:.0f} s ({e['stopped']}), first step {e['first_step_s']:.0f} s, "
              f"load {e['load_average_start']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

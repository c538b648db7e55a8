"""Experiment: SIGINT and SIGTERM at many moments of every command, and how each run ended.

    .venv/bin/python -m experiments.signal_trials [--commands map tune ...] [--repeat 1]

Each trial starts a short command (``tests/signal_trials.py``), sends the signal at a moment (fixed
delays from 0.02 s, the first instant the handler is in place, the compilation, the writing of a
file) and judges the end: status 130 / 143, the interrupt line last, no traceback or crash, no
temporary file left, every file whole. Trials whose signal came before furuta-jax's handler was in
place (the interpreter's own start-up) are tallied apart, as are those that came after the command
had finished. Writes experiments/results/signal_trials.json.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from signal_trials import trial  # noqa: E402

MOMENTS = (0.02, 0.05, 0.1, "startup", 0.3, 1.0, 2.0, "compile", "writing")
GAINS = {"p1": 600, "p2": 28000, "p3": 50, "p4": 1500, "c1": 15, "c2": 10, "gamma": 0.5}


def commands(base: Path) -> dict[str, list[str]]:
    """name -> arguments (``{out}``: the trial's output folder); short runs of every command."""
    (base / "gains.json").write_text(json.dumps(GAINS))
    (base / "cases.json").write_text(json.dumps([{"ic": [0.1, 0, 0.1, 0]}, {"ic": [0, 0, 0.2, 0]}]))
    return {
        "map": ["map", "--controller", "lqr", "--grid", "4", "--t-final", "0.5", "--out", "{out}"],
        "evaluate": ["evaluate", "--gains", str(base / "gains.json"), "--cases", str(base / "cases.json"),
                      "--t-final", "0.5", "--out", "{out}/result.json"],
        "animate": ["animate", "--controller", "lqr", "--t-final", "0.5", "--out", "{out}/run.gif"],
        "tune": ["tune", "--t-final", "0.3", "--steps", "2", "--out", "{out}"],
        "reproduce": ["reproduce", "--t-final", "0.3", "--out", "{out}"],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commands", nargs="+", default=["map", "evaluate", "animate", "tune", "reproduce"])
    parser.add_argument("--repeat", type=int, default=1, help="trials per (command, moment, signal)")
    args = parser.parse_args(argv)
    base = Path(tempfile.mkdtemp(prefix="signal_trials_"))
    table = commands(base)
    records, start = [], time.perf_counter()
    for name in args.commands:
        argv_t = table[name]
        for moment in MOMENTS:
            for signum in (signal.SIGINT, signal.SIGTERM):
                for k in range(args.repeat):
                    out = base / f"{name}_{moment}_{signum}_{k}"
                    run = [a.replace("{out}", str(out)) for a in argv_t]
                    out.mkdir()  # so that a temporary file beside a file output is seen
                    r = {"command": name, **trial(run, out, moment, signum, timeout=600)}
                    records.append(r)
                    print(json.dumps({k2: r[k2] for k2 in ("command", "moment", "signal", "sent_at_s", "hit",
                                                            "handler_installed", "returncode", "ok")}), flush=True)
    tally = {"trials": len(records),
             "before_handler": sum(r["hit"] and r["handler_installed"] is False for r in records),
             "after_finish": sum(not r["hit"] for r in records)}
    judged = [r for r in records if r["hit"] and r["handler_installed"] is not False]
    tally.update(judged=len(judged), judged_ok=sum(r["ok"] for r in judged),
                 finished_ok=sum(r["ok"] for r in records if not r["hit"]))
    result = {"tally": tally, "load_average": os.getloadavg(), "wall_s": round(time.perf_counter() - start, 1),
              "records": records}
    path = ROOT / "experiments" / "results" / "signal_trials.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(tally))
    return 0


if __name__ == "__main__":
    sys.exit(main())

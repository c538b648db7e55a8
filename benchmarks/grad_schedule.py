"""The gradient's checkpoint schedule, measured: ``jax.value_and_grad`` of the summed ITSE through
``rollout_batch`` as a user calls it, against the forward pass, for several chunk sizes.

    python -m benchmarks.grad_schedule                       # 64 x 20 s; rows into benchmarks/results_scale.json
    python -m benchmarks.grad_schedule --rollouts 8 --t-final 1 --no-write

*before*: the code of ``BEFORE_COMMIT`` (exported with ``git archive``: the chunk schedule, each
stage re-run whole in its backward pass, components read by index); *after*: this checkout, its default schedule (``SimConfig(chunk=None)``) and
other chunk sizes, and ``checkpoint=True`` (each step re-run as well). Each code runs in its own
process on one core (``taskset -c 0`` where there is one), the variants one after the other.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEFORE_COMMIT = "d0d1249"
"""main before the stage's checkpoint kept sin, cos and the law's power and before the split reads of
the state, the gains and the observer (each stage already re-run in its own backward pass)."""
AFTER = [[False, None], [False, 25], [False, 100], [True, 100]]
"""(checkpoint, chunk) variants of this checkout (chunk None: the default schedule)."""


def _times(fn, reps: int) -> tuple[float, float]:
    """(least wall seconds, least CPU seconds of the process) of ``reps`` calls of fn
    (:func:`benchmarks.workload.least_times`)."""
    from benchmarks.workload import least_times

    return least_times(fn, reps)


def measure(n: int, t_final: float, variants, reps: int) -> list[dict]:
    """One row per (checkpoint, chunk) variant, in this process."""
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    from benchmarks import workload as W
    from benchmarks.tasks_cost import _objective_factory

    ctrl, plant = W.paper_setup()
    z0 = W.tuning_ics(n)
    rows = []
    for ck, chunk in variants:
        cfg = W.config(t_final, checkpoint=ck, chunk=chunk)
        obj, theta = _objective_factory(ctrl, plant, z0, cfg)
        fwd, vg = jax.jit(obj), jax.jit(jax.value_and_grad(obj))
        W.block(fwd(theta))
        value, grad = W.block(vg(theta))
        temp = vg.lower(theta).compile().memory_analysis().temp_size_in_bytes
        # Alternated, the least of each: this machine's speed drifts over seconds (shared), which
        # all of one and then all of the other turned into the ratio.
        tf = cf = tg = cg = float("inf")
        for _ in range(reps):
            w, c = _times(lambda: W.block(fwd(theta)), 1)
            tf, cf = min(tf, w), min(cf, c)
            w, c = _times(lambda: W.block(vg(theta)), 1)
            tg, cg = min(tg, w), min(cg, c)
        block = cfg.block_steps() if hasattr(cfg, "block_steps") else cfg.chunk
        rows.append({"checkpoint": ck, "chunk": chunk, "block": block, "fwd": tf, "vg": tg, "ratio": tg / tf,
                     "fwd_cpu": cf, "vg_cpu": cg, "cpu_ratio": cg / cf,
                     "temp_mb": temp / 1e6, "rss_mb": W.peak_rss_mb(), "value": float(value),
                     "grad": {k: np.asarray(v).tolist() for k, v in grad.items()}, "load": os.getloadavg()[0]})
        print("ROW " + json.dumps(rows[-1]), flush=True)
    return rows


def _schedule(code: str, ck: bool, chunk) -> str:
    if code == "before":
        return "the default then: chunks re-run, each stage re-run whole"
    if ck:
        return "chunks re-run, each step re-run (checkpoint=True)"
    return ("the default: chunks of ~sqrt(steps) re-run, each stage re-run but for its kept values" if chunk is None
            else "chunks re-run")


def _run(code_dir: str | None, args) -> list[dict]:
    prefix = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)  # as a Python user runs it: the options ``import furuta_jax`` sets (none before it did)
    if args.fast_loops:  # as the furuta-jax command (and so tune) runs it
        from furuta_jax.cli.xla_setup import _with_option

        env["XLA_FLAGS"] = _with_option("")
    env["PYTHONPATH"] = os.pathsep.join([*([code_dir] if code_dir else []), str(ROOT)])
    variants = [[False, None]] if code_dir else (json.loads(args.variants) if args.variants else AFTER)
    cmd = [*prefix, sys.executable, "-c", "import sys, json; from benchmarks.grad_schedule import measure; "
           f"measure({args.rollouts}, {args.t_final}, json.loads(sys.argv[1]), {args.reps})", json.dumps(variants)]
    proc = subprocess.run(cmd, env=env, cwd=code_dir or ROOT, capture_output=True, text=True)
    rows = [json.loads(line[4:]) for line in proc.stdout.splitlines() if line.startswith("ROW ")]
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rollouts", type=int, default=64)
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--no-write", action="store_true", help="print the rows instead of storing them")
    ap.add_argument("--fast-loops", action="store_true", help="with the furuta-jax command's XLA:CPU loop option (as tune runs)")
    ap.add_argument("--variants", help="JSON list of [checkpoint, chunk] for this checkout (default: AFTER)")
    ap.add_argument("--after-only", action="store_true", help="skip the code before")
    args = ap.parse_args(argv)
    out = []
    with tempfile.TemporaryDirectory() as old:
        archive = subprocess.run(["git", "archive", BEFORE_COMMIT, "furuta_jax"], cwd=ROOT, capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", old], input=archive, check=True)
        for code, folder in (("before", old), ("after", None))[1 if args.after_only else 0:]:
            for row in _run(folder, args):
                out.append({"code": code, "schedule": _schedule(code, row["checkpoint"], row["chunk"]), **row})
    result = {"rollouts": args.rollouts, "t_final": args.t_final, "before_commit": BEFORE_COMMIT,
              "flags": "the furuta-jax command's XLA:CPU loop option" if args.fast_loops else "no XLA flags (as from Python)",
              "rows": out}
    if args.no_write:
        print(json.dumps(result, indent=1))
        return 0
    from benchmarks.report import store_scale

    store_scale("gradients_fast_loops" if args.fast_loops else "gradients", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())

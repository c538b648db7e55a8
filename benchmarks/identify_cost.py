"""The identifier's derivatives, measured: per Levenberg-Marquardt iteration, the forward pass against
the Jacobian the iteration needs, and the reverse-mode gradient of the scalar loss beside them.

    python -m benchmarks.identify_cost              # before and after; into benchmarks/results_identify.json
    python -m benchmarks.identify_cost --no-write   # print the rows only

The problem is the one ``python -m experiments.identify_synthetic`` solves: two 5 s runs at 1 kHz
through a 4096-count encoder, segments of 0.5 s (20 segments of 500 samples, 20,000 residuals and the
prior's, 9 plant unknowns and 4 per segment: 89). *before*: the code of ``BEFORE_COMMIT`` (exported
with ``git archive``); *after*: this checkout. Each code runs in its own process on one core
(``taskset -c 0`` where there is one), ``--processes`` of each, the codes alternating. In a process
the figures are timed in ``--rounds`` rounds, each figure in turn ``--reps`` calls per round, after
a first (compiling) call, so that the load of the shared machine moves them alike; per figure the
least wall and CPU seconds over all rounds and processes of its code:

- *forward*: the weighted residuals of all segments (one compiled program; like every figure, timed
  until its values are ready on the device);
- *trial cost*: the cost of a trial step as the iteration evaluates it;
- *linearisation*: what an iteration computes before its damping loop: the residuals' Jacobian in the
  plant and the segment states (13 tangents per segment) and the normal equations' blocks;
- *one column*: one Jacobian-vector product of all segments (one tangent), the unit of forward mode;
- *value_and_grad*: ``jax.value_and_grad`` of the cost 0.5 |r|^2 in all 89 unknowns (reverse mode);
- *LM step*: ``_levenberg_marquardt`` with ``max_steps=1`` (its start's cost, one linearisation, the
  damping loop's trials);
- *fit*: ``fit(runs, segment=0.5, starts=4)`` first (compilation included) and again (warm).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results_identify.json"
BEFORE_COMMIT = "9af54d4"
"""main before the segments' simulation carried its state as 4 lane-wide values in the combinations'
equations and re-ran each RK4 step whole in reverse mode (each step then kept its sines and cosines).
The prose's earlier figures compare to 12ba8d3, before the Jacobian came with its values and the normal
equations' blocks; this module's git history measured that code."""
G, SUBSTEPS, SEGMENT = 9.81, 1, 0.5


def _interleaved(figures: dict, reps: int, rounds: int) -> dict:
    """{name: {wall, cpu}}: least wall and CPU seconds (the process's) of each figure's function over
    ``rounds`` rounds of ``reps`` calls each, after a first call; each round times every figure once in
    turn, so that a change of the machine's load between figures moves all of them alike."""
    from benchmarks.workload import least_times

    for fn in figures.values():
        fn()
    out = {name: {"wall": float("inf"), "cpu": float("inf")} for name in figures}
    for _ in range(rounds):
        for name, fn in figures.items():
            wall, cpu = least_times(fn, reps)
            out[name] = {"wall": min(out[name]["wall"], wall), "cpu": min(out[name]["cpu"], cpu)}
    return out


def _temp_mb(jitted, *args, **kw) -> float | None:
    try:
        return jitted.lower(*args, **kw).compile().memory_analysis().temp_size_in_bytes / 1e6
    except Exception:  # noqa: BLE001 (a backend without memory analysis)
        return None


def measure(reps: int, rounds: int = 1) -> dict:
    """The figures of the module docstring for the code ``furuta_jax`` is imported from, in this process."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from benchmarks.workload import load_average, peak_rss_mb
    from experiments.identify_synthetic import runs
    from furuta_jax.identify import fit
    from furuta_jax.identify import shooting as S

    load0 = load_average()
    train = runs(5.0)[:2]
    samples = int(round(SEGMENT / train[0].dt))
    data, _, _ = S._segments(train, samples)
    ref, scale = (jnp.asarray(x) for x in S.initial_kappa(train))
    theta = jnp.asarray(S._theta_of(np.asarray(ref), np.asarray(ref), np.asarray(scale)))
    delta = jnp.zeros((data[0].shape[0], 4))
    kappa = S._kappa_of(theta, ref, scale)

    fits, compiles = {}, []
    jax.monitoring.register_event_duration_secs_listener(
        lambda name, secs, **kw: compiles.append(name) if name.endswith("backend_compile_duration") else None)
    t0 = time.perf_counter()
    first = fit(train, segment=SEGMENT, starts=4)
    fits["fit_first_s"] = time.perf_counter() - t0
    n_first = len(compiles)
    t0, c0 = time.perf_counter(), time.process_time()
    warm = fit(train, segment=SEGMENT, starts=4)
    fits["fit_warm_s"], fits["fit_warm_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    fits["compiles"] = {"first_fit": n_first, "warm_fit": len(compiles) - n_first}
    fits["fit_steps"], fits["fit_kappa"] = warm.steps, list(warm.kappa.values())
    fits["fit_se"] = list(warm.se.values())
    fits["fit_cost"] = min(first.costs)
    fwd = jax.jit(lambda k, dl, d: S._data_residuals(k, dl, d, G, SUBSTEPS))
    loss = lambda x: 0.5 * jnp.sum(fwd(x[:9], x[9:].reshape(-1, 4), data) ** 2)  # noqa: E731
    x0 = jnp.concatenate([kappa, delta.ravel()])
    vg = jax.jit(jax.value_and_grad(loss))
    col = jax.jit(lambda x, t: jax.jvp(lambda y: fwd(y[:9], y[9:].reshape(-1, 4), data), (x,), (t,)))
    tangent = jnp.zeros_like(x0).at[0].set(1.0)
    lin = lambda: S._gauss_newton(theta, delta, ref, scale, data, g=G, substeps=SUBSTEPS)  # noqa: E731
    cost = lambda: float(S._cost(theta, delta, ref, scale, data, g=G, substeps=SUBSTEPS))  # noqa: E731
    jac_prog, jac_args = S._normal_blocks, (kappa, delta, data)
    t0 = time.perf_counter()
    jax.block_until_ready(jac_prog(*jac_args, g=G, substeps=SUBSTEPS))
    jac_first = time.perf_counter() - t0
    lm = lambda: S._levenberg_marquardt(theta, delta, np.asarray(ref), np.asarray(scale), data, g=G,  # noqa: E731
                                        substeps=SUBSTEPS, max_steps=1)
    # every figure waits for its values on the device (the forward pass as the gradient: not copied to NumPy)
    row = _interleaved({"forward": lambda: jax.block_until_ready(fwd(kappa, delta, data)),
                        "trial_cost": cost,
                        "linearisation": lin,
                        "jacobian_program": lambda: jax.block_until_ready(jac_prog(*jac_args, g=G, substeps=SUBSTEPS)),
                        "column": lambda: jax.block_until_ready(col(x0, tangent)),
                        "value_and_grad": lambda: jax.block_until_ready(vg(x0)),
                        "lm_step": lm}, reps, rounds)
    row.update(fits, jacobian_first_s=jac_first)
    row["temp_mb"] = {"forward": _temp_mb(fwd, kappa, delta, data),
                      "jacobian": _temp_mb(jac_prog, *jac_args, g=G, substeps=SUBSTEPS),
                      "value_and_grad": _temp_mb(vg, x0)}
    n_seg = int(data[0].shape[0])
    row.update(segments=n_seg, samples=samples, residuals=int(np.prod(data[2].shape)) + 1, unknowns=9 + 4 * n_seg,
               tangents_per_segment=13, rss_mb=peak_rss_mb(), load_start=load0, load_end=load_average())
    return row


def _run(code_dir: str | None, reps: int, rounds: int) -> dict:
    prefix = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)  # as a Python user runs it: the options ``import furuta_jax`` sets
    env["PYTHONPATH"] = os.pathsep.join([*([code_dir] if code_dir else []), str(ROOT)])
    cmd = [*prefix, sys.executable, "-c", "import json, furuta_jax; from benchmarks.identify_cost import measure; "
           f"r = measure({reps}, {rounds}); r['code_file'] = furuta_jax.__file__; print('ROW ' + json.dumps(r))"]
    proc = subprocess.run(cmd, env=env, cwd=code_dir or ROOT, capture_output=True, text=True)
    rows = [json.loads(line[4:]) for line in proc.stdout.splitlines() if line.startswith("ROW ")]
    if proc.returncode != 0 or not rows:
        print(proc.stderr[-3000:], file=sys.stderr)
        return {}
    return rows[0]


def _least(rows: list) -> dict:
    """The first process's row with each timed figure the least over all the processes' rows (the
    loads at start and end: the least and the largest over them)."""
    rows = [r for r in rows if r]
    if not rows:
        return {}
    out = dict(rows[0])
    for key, value in rows[0].items():
        if isinstance(value, dict) and set(value) == {"wall", "cpu"}:
            out[key] = {c: min(r[key][c] for r in rows) for c in ("wall", "cpu")}
    out["load_start"] = [min(r["load_start"][i] for r in rows) for i in range(3)]
    out["load_end"] = [max(r["load_end"][i] for r in rows) for i in range(3)]
    for key in ("fit_warm_s", "fit_first_s", "jacobian_first_s"):  # wall seconds: the least too
        out[key] = min(r[key] for r in rows)
    return out


def _ratio(row: dict) -> float | None:
    """The gradient's CPU seconds over the forward pass's, in one process's row."""
    try:
        return row["value_and_grad"]["cpu"] / row["forward"]["cpu"]
    except (KeyError, TypeError, ZeroDivisionError):
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=3, help="calls per figure and round")
    ap.add_argument("--rounds", type=int, default=8, help="rounds of every figure in turn, per process")
    ap.add_argument("--processes", type=int, default=2, help="processes per code, the codes alternating")
    ap.add_argument("--no-write", action="store_true", help="print the rows instead of storing them")
    args = ap.parse_args(argv)
    out, runs = {}, {"before": [], "after": []}
    with tempfile.TemporaryDirectory() as old:
        archive = subprocess.run(["git", "archive", BEFORE_COMMIT, "furuta_jax"], cwd=ROOT, capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", old], input=archive, check=True)
        for i in range(args.processes):
            for code, folder in (("before", old), ("after", None)):
                row = _run(folder, args.reps, args.rounds)
                runs[code].append(row)
                print(code, i, json.dumps(row), flush=True)
    for code, rows in runs.items():
        out[code] = _least(rows)
    from benchmarks.runner import cpu_name

    result = {"before_commit": BEFORE_COMMIT, "reps": args.reps, "rounds": args.rounds, "processes": args.processes,
              "segment_s": SEGMENT, "substeps": SUBSTEPS, "cpu": cpu_name(), "rows": out,
              "ratios": {code: [_ratio(r) for r in rows] for code, rows in runs.items()}}
    if args.no_write:
        return 0
    from furuta_jax.output.io import write_json

    write_json(RESULTS, result)
    from benchmarks.report import write

    write()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Render the "Issue 11" section of BENCHMARKS.md from ``benchmarks.issue11``'s results."""

from __future__ import annotations

from furuta_jax.output.markdown import table

from benchmarks import report_startup
from benchmarks.report import _f, _mmm


def _get(results, name, variant=None, label=None):
    for t in results["tasks"]:
        r = t["result"]
        if t["task"] == name and (variant is None or t["variant"] == variant) and "error" not in r:
            if label is None or r.get("label") == label:
                return r
    return None


def _numba(results, solver, n, threads=1):
    ref = _get(results, "references")
    for row in (ref or {}).get("rows", []):
        if row["impl"] == "numba" and row["solver"] == solver and row["n"] == n and row["devices"] == threads:
            return row["ns_per_traj_step"]["min"]
    return None


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def render(results) -> str:
    m = results["meta"]
    sb, sa = _get(results, "single", "before"), _get(results, "single", "after")
    gb, ga = _get(results, "grad", "before"), _get(results, "grad", "after")
    mb, m3, mauto = (_get(results, "map_dt", label=x) for x in ("before", "after_1e-3", "after_auto"))
    labels = results.get("labels", {})
    sim = lambda s: s and s["simulate_s"]["min"]  # noqa: E731
    b8 = lambda s: s and _ratio(s["batch8_s"]["min"], s["simulate_s"]["min"])  # noqa: E731
    grow = lambda g: g and g["rows"][0]  # noqa: E731
    lab = labels.get("after_auto_vs_rk4_1e-5")
    su = _get(results, "startup")
    rep = _get(results, "reproduce")
    rows = [
        ["1. `furuta-jax reproduce` <= 20 s from a cold start, compile included (empty compilation cache; "
         "warm: the cache of the first run)", "86-112 s (issue); 24 s cold, 16 s warm (last round)",
         f"{_f(rep and rep['cold_s']['min'])} s cold, {_f(rep and rep['warm_s']['min'])} s warm"
         + ("" if not rep else "; Table 1 equal" if rep["tables_equal"] else "; **Table 1 differs**"),
         "yes" if rep and rep["cold_s"]["min"] <= 20 and rep["tables_equal"] else "**no**"],
        ["2. one 20 s trajectory (Lawson RK4, dt 1e-3), warm, <= 0.1 s", f"{_f(sim(sb))} s", f"{_f(sim(sa))} s",
         "yes" if sim(sa) is not None and sim(sa) <= 0.1 else "**no**"],
        ["2. batch of 8 <= 2x one trajectory", f"{_f(b8(sb))}x", f"{_f(b8(sa))}x", "yes" if b8(sa) and b8(sa) <= 2 else "**no**"],
        ["4. default 128 x 128 map <= 10 s (compile included), >= 99.5 % labels equal to RK4 at 1e-5",
         f"{_f(mb and mb['time_to_map_s'])} s (dt 1e-3)",
         f"{_f(mauto and mauto['time_to_map_s'])} s (dt {_f(mauto and mauto['dt'])} by the rule); "
         f"{_f(m3 and m3['time_to_map_s'])} s at dt 1e-3; labels {_f(lab and 100 * lab['equal_fraction'], 4)} % of {lab and lab['points']}",
         "yes" if mauto and mauto["time_to_map_s"] <= 10 and lab and lab["equal_fraction"] >= 0.995 else "**no**"],
        ["6. value_and_grad <= 4x forward at 64 x 20 s, peak RSS <= 2 GB",
         f"{_f(gb and grow(gb)['ratio'])}x, {_f(gb and grow(gb)['peak_rss_mb'])} MB",
         f"{_f(ga and grow(ga)['ratio'])}x, {_f(ga and grow(ga)['peak_rss_mb'])} MB",
         "yes" if ga and grow(ga)["ratio"] <= 4 and grow(ga)["peak_rss_mb"] <= 2048 else "**no**"],
        ["7. per-step cost next to numba's Lawson RK4 step (ns, 1 thread / 1 device, N = 1 and N = 1024)",
         f"{_f(sb and sb['ns_per_step_single'])} / {_f(sb and sb['n1024']['ns_per_traj_step']['min'])}",
         f"{_f(sa and sa['ns_per_step_single'])} / {_f(sa and sa['n1024']['ns_per_traj_step']['min'])}; numba "
         f"{_f(_numba(results, 'lawson_rk4', 1))} / {_f(_numba(results, 'lawson_rk4', 1024))}"
         + (report_startup.step_summary(su) if su else ""), "measured"],
    ]
    if su:
        rows.insert(3, report_startup.target_row(su))
    out = [
        "## Issue 11: single trajectories, the step the physics allows, gradients (before / after)",
        "",
        f"Produced by `python -m benchmarks.issue11` on {m['cpu']}, {m['cpu_count']} cores, started {m['started']}, "
        f"{m['wall_s'] / 60:.1f} min in all; load average {', '.join(f'{v:.1f}' for v in m['load_average_start'])} at the "
        f"start and {', '.join(f'{v:.1f}' for v in m['load_average_end'])} at the end (the machine was shared with other "
        "jobs: absolute times are inflated and noisy, before and after ran one after the other in fresh processes). "
        f"*Before*: furuta_jax of commit {m['before_commit'][:7]} (main before this work), without the XLA:CPU "
        "small-loop option; *after*: this checkout as the `furuta-jax` command runs it (`furuta_jax.cli.xla_setup`). "
        "Times are the minimum over repetitions; `benchmarks/results_issue11.json` holds every number.",
        "",
        table(["target", "before", "after", "met"], rows),
        "",
        "JAX devices of each task (item 8: the tasks size their blocks by platform, `benchmarks.workload.default_block`): "
        + "; ".join(sorted({f"{t['task']}: {d['count']} x {d['platform']} ({d['kind']})" for t in results["tasks"]
                            for d in [t["result"].get("jax_devices")] if d})) + ".",
    ]
    if sb or sa:
        srows = []
        for name, s in (("before", sb), ("after", sa)):
            if s:
                srows.append([name, _mmm(s["simulate_s"]), _mmm(s["rollout_s"]), _mmm(s["batch8_s"]), _f(s["ns_per_step_single"]),
                              _f(s["n1024"]["ns_per_traj_step"]["min"]), f"{s['kernels']['fusions']} / {s['kernels']['small_calls']}"])
        out += ["", "Single trajectory, 20 s, IC-(1), Lawson RK4 at dt = 1e-3 (20,000 steps), one device:", "",
                table(["code", "simulate() (s)", "jit(rollout) (s)", "simulate_batch N = 8 (s)", "ns per step (rollout)",
                       "ns per traj-step N = 1024", "fused kernels / loops compiled as one function"], srows)]
        brows = [[name, *(_f(_ratio(s["batch_s"][k]["min"], s["simulate_s"]["min"])) + "x" for k in sorted(s["batch_s"], key=int))]
                 for name, s in (("before", sb), ("after", sa)) if s and "batch_s" in s]
        if brows:
            sizes = sorted((sa or sb)["batch_s"], key=int)
            out += ["", "`simulate_batch` of N trajectories (the same 20 s runs) over one trajectory's `simulate()`, minimum times:",
                    "", table(["code", *(f"N = {k}" for k in sizes)], brows)]
        if sb and sa:
            import numpy as np

            a, b = np.asarray(sa["metrics_ic1"]), np.asarray(sb["metrics_ic1"])
            out += ["", f"Table-1 metrics of IC-(1), after against before: largest relative difference {_f(float(np.max(np.abs(a - b) / np.abs(b))))}."]
    mrows = []
    for name, r in (("before, dt 1e-3", mb), ("after, dt 1e-3", m3), ("after, dt by the rule", mauto)):
        if r:
            mrows.append([name, r["devices"], _f(r["dt"]), _f(r["time_to_map_s"]), _f(r["second_run_s"]), _f(r["stabilized_fraction"])])
    if mrows:
        out += ["", "Default map (`furuta_jax.maps.compute_map`, 128 x 128, 10 s, NDO-SMC, varied plant, disturbances) in a "
                "fresh process, all devices; *time to map* includes tracing and compilation, *second run* is the same map again "
                "in the same process:", "", table(["code", "devices", "dt (s)", "time to map (s)", "second run (s)", "stabilized"], mrows)]
    if labels:
        out += ["", table(["labels compared", "points", "equal"], [[k, v["points"], f"{100 * v['equal_fraction']:.2f} %"] for k, v in labels.items()])]
    grows = []
    for name, g in (("before", gb), ("after", ga)):
        if g:
            r = grow(g)
            grows.append([name, r.get("chunk"), r["rollouts"], r["t_final"], _mmm(r["forward_s"]), _mmm(r["value_and_grad_s"]), _f(r["ratio"]),
                          f"{_f(r['forward_first_call_s'])} / {_f(r['grad_first_call_s'])}", _f(r["peak_rss_mb"])])
    if grows:
        out += ["", "Gradients (`benchmarks.tasks_cost.task_grad`, checkpointed chunks of the given steps; *after* with "
                "`rollout_batch`, as `tuning` runs it):", "",
                table(["code", "chunk (steps)", "rollouts", "horizon (s)", "forward (s)", "value_and_grad (s)", "ratio", "first call fwd / grad (s)",
                       "peak RSS (MB)"], grows)]
    ref = _get(results, "references")
    if ref:
        nrows = [[r["solver"], _f(r["dt"]), r["devices"], r["n"], _mmm(r["ns_per_traj_step"])] for r in ref["rows"] if r["impl"] == "numba"]
        out += ["", "numba (`benchmarks/numba_ref.py`, one trajectory per thread, state in registers), RK4 and the same Lawson "
                "RK4 step as furuta-jax's fast setting:", "", table(["solver", "dt (s)", "threads", "N", "ns per traj-step"], nrows)]
    if su:
        out += report_startup.render(su, lambda solver, n, threads: _numba(results, solver, n, threads))
    out += ["", NOTES]
    return "\n".join(out)


NOTES = """### What changed, what was tried (issue 11)

- **Loops compiled as one function.** XLA:CPU runs each fused kernel of a loop body as a separate
  task (about 180 per closed-loop step, each at a fixed cost of the order of 0.1 us), which is
  what a single trajectory paid. Its small-loop hoisting pass compiles a `while` loop whose
  iteration touches fewer bytes than a threshold (backend option
  `xla_cpu_small_while_loop_byte_threshold`, default 1024) into one native function;
  `furuta_jax.cli.xla_setup.enable_fast_loops` raises it to 1e9 before JAX starts (the `furuta-jax`
  command and the benchmarks do; `FURUTA_JAX_FAST_LOOPS=0` turns it off), so the whole time loop
  becomes one function. Results are unchanged to rounding (test: statuses equal, metrics within
  1e-12 relative, `tests/test_fast_loops.py`). It is a process-wide XLA flag, so importing the
  package still changes nothing.
- **Per-call work of `simulate()`.** The step-size check (Jacobian, eigenvalues, the observer
  matrix built by eager scatters) ran on every call; a triple (controller, plant, config) that
  passed is now remembered by value, and leaves already strongly typed in the simulation dtype
  are no longer re-cast.
- **Tried for single trajectories before that** (ad-hoc runs on the loaded machine, same-run
  comparisons): unrolling the 4-stage loop halved the single-trajectory time without the option
  and gained nothing with it (kept as a loop); stacking the state into one vector at the stage
  boundaries changed no kernel count (XLA's simplifier folds the slice-of-concatenate pairs away);
  `--xla_cpu_use_thunk_runtime=false` is no longer supported by this XLA, and there is no
  multi-output-fusion flag for CPU.
- **The map's step.** `furuta-jax map` without `--dt` takes `furuta_jax.sim.stepsize.auto_dt`: the
  solvers' stability rule on the rates the solver samples, divided by 2, at most 1e-2 s, from a
  ladder of steps dividing the horizon (and the sample period with `--ts`). For the paper's
  NDO-SMC (Lawson RK4) the rule's limit is 5.4e-2 s, so 1e-2 s: every label of the 16 x 16
  sub-grid equals RK4 at 1e-5 and every label of the full map equals the 1e-3 map (tables above).
  Maps also stop a block at the end of a tenth of the horizon once all its trajectories had their
  event (`SimConfig.early_exit`, results unchanged). With the batch-level loops below the default
  map now takes 6.8 s from a fresh Python process (compile included, no persistent cache), and
  `furuta-jax map` 8.4 s cold / 6.9 s with its cache filled (ad-hoc, idle machine; 10.4 / 8.6 s
  before them).
- **Batch-level time loops (`rollout_batch`).** `simulate_batch`, maps and the tuning objective
  used to `vmap` the whole single-trajectory run. JAX batches a `while_loop`/`scan` by tracing its
  body, and traces it again whenever a carry that started unbatched (a flag, a zero) comes out
  batched; with the loops nested three deep (chunks, steps, Runge-Kutta stages) most of the time
  to trace a map went there. Now loop carries start batched (`furuta_jax._internal.batching.filled_like`)
  and `furuta_jax.rollout_batch` runs the loops over the whole batch with only the step vmapped,
  so each body is traced once: tracing the 32 x 32 map's program went from 0.92 s to 0.32 s
  (ad-hoc, idle). The early-exit loop runs while any lane is alive, and a finished lane is frozen
  by the step's own event logic, so the results are those of the vmap (equal to 1e-12 in
  `tests/test_rollout_batch.py`, bit-identical map labels and ITSE to 1e-13 on the default map);
  at N = 1024 over 10 s with early exit it also ran faster (1.80 s against 2.49 s, one ad-hoc
  side-by-side run).
- **reproduce (target 1, met in this round).** The first round removed host-side JAX operations
  that each compiled a small program (228 XLA compilations in a cold run, 50 after), started each
  batched call as soon as its inputs were checked and drew Table 1's figures while the other calls
  ran: 24 s cold and 16 s warm in the last round's run. What was left was about 39 s of CPU for
  2 cores: 7 simulation programs at 1-3 s of XLA compilation each (2-5 s side by side), 4-7 step
  checks at 0.3-1.3 s each, about 5 s of figures. This round:
  - *One program per simulation setting.* `furuta_jax.controllers.Switched` holds one
    law of each type and, per trajectory, the index of the law applied; every law's state runs
    alongside, so a trajectory is the one its own law gives alone (to 1e-12 in
    `tests/test_switched.py`). The three budget laws now share one program, and so do the
    NDO-SMC's and the LQR's continuous runs: 4 programs instead of 7. Table 1 and the figures are
    unchanged (largest relative change 7e-16; the figures are pixel-identical).
  - *Sampled runs traced their per-sample program twice* (the chunk's loop and the recorded last
    sample of each chunk); the record now rides in the loop state, so it is traced once. A budget
    program compiled in 2.3-3.4 s, now 1.3-1.8 s (each alone, ad hoc).
  - *exp of the observer blocks in closed form* (`furuta_jax._internal.linalg.expm_blocks`: 2 x 2 blocks by
    c I + s (M - tau I), checked against scipy, an exact rational reference and finite
    differences) instead of `jax.scipy.linalg.expm` (Pade approximants and LU solves, about 0.5 s
    of compilation and up to 0.4 s of tracing under `vmap` in every Lawson or sampled NDO-SMC
    program, maps and tuning included). The rounding change moves the sampled budget runs (sgn()
    switching and encoder rounding amplify it): the NDO-SMC budget row is now 1.9e-3 from the
    reference instead of 6.1e-3 (`experiments/results/reproduce_timing.json`); everything else
    moved by at most 1.1e-13 (Table 1).
  - *Figures with fixed margins* instead of `tight_layout`, whose extra layout pass was 40 % of
    the drawing: the 8 figures take 2.9 s of CPU instead of 4.8 s (same data, checked by eye).
  - *Step checks side by side* on the worker threads, queued ahead of the runs (they compiled one
    after the other in the main thread before); every run starts once all have passed, so a bad
    input still fails before anything is written (tested).
  Measured: the table above (18.6 s cold, 11.3 s warm; 17.9 s and 12.4 s in an earlier run of this round); `experiments.reproduce_timing` 16.2 s cold
  with 25.5 s of CPU (was 23.8 s and 38.6 s), 10.8 s warm; ad-hoc cold runs 16-21 s depending on
  the other jobs on the machine. The RK4 reference (`--reference`) takes 29 s.
- **Small batches (target 2b missed).** With the loop compiled as one function, a batch of 8
  costs 3-5x one trajectory (table above; before: 1.2-1.6x, but each run took 10x longer): one trajectory keeps
  its state in registers, the 8-lane batch writes every intermediate (8,) array to memory between
  the fused loops inside the function, which costs about as much per lane-step as a batch of 1024
  (about 290 ns against 200-320 ns), while the C program's 8-lane SIMD step costs about 43 ns.
  In one ad-hoc series (20 s, one device, N = 1, 2, 4, 8, 16, 64: 19.9, 44.7, 34.9, 68.3, 102,
  245 ms) a batched step costs about 2.1 us plus 160 ns per lane: the fixed part is the ~120 fused
  loops of a step, each with its own loop over the lanes, which the scalar program does not have
  (1 us per step in all). Meeting 2x at N = 8 would need a batched step below 2 us. Unrolling the
  stage loop made N = 8 slower (tried); sharding 8 trajectories over the 2 devices does not help
  since 4 lanes cost about what 8 do.
- **Gradients (target 6 missed).** The option made `value_and_grad` faster but the forward pass
  faster still. Changes since: checkpointing every 100 steps instead of 2000 (now the `tune`
  default; the losses do not depend on it, tested), the batch-level loops, and with
  `SimConfig.checkpoint` each step rematerialised from its carry (`jax.checkpoint` with
  `nothing_saveable` around the step, inside the checkpointed chunk), so the backward pass reads
  one step's intermediates at a time instead of a chunk's: about 6x the forward pass and under
  0.6 GB in the table above (11.8x two rounds ago, 6.5x before the small-loop option). Tried: no
  checkpointing (2.9 s, 2.5 GB: memory-bound); chunks of 20-200 steps (all about 7x before the
  per-step rematerialisation); the per-step rematerialisation without the chunk-level checkpoint
  (one forward recomputation fewer in theory; 1.27-1.32 s against 1.23 s, alternated in one
  process: no gain); the gains broadcast to the lanes before the loop, so that the backward pass
  accumulates per-lane cotangents instead of reducing over the lanes at every step (slower: 2.1 s
  against 1.6 s side by side); forward mode over the 7 gains (`--grad-mode forward`: 16x). So the
  reverse pass of the step itself is what costs; a hand-written adjoint of the Lawson step was not
  attempted.
- **Per step against numba and C (item 7).** The item-7 row of the table: furuta-jax's Lawson step
  for one trajectory is within about 1.1-1.6x of numba's and the scalar C loop's; at N = 1024 it is
  at or below numba's per trajectory-step, and about 4x the AVX-512 C loop's (which holds 8 lanes in
  registers; XLA's fused loops store each intermediate array). numba's figures moved most with the
  load, so these ratios are not stable numbers; the programs ran one after the other.
- **numba's Lawson step.** `benchmarks/numba_ref.py` runs the same Lawson RK4 step (propagators
  exp(L dt/2), exp(L dt) per observer channel; agreement with furuta_jax to 1e-9 relative is a
  test), so the per-step distance to a compiled loop is like-for-like.
- **C reference (items 5 and 7).** `benchmarks/c_ref/furuta_ref.c` is the same closed loop in
  C99 + OpenMP, one trajectory per iteration (*scalar*) or 8 per AVX-512 vector (*SIMD*, glibc's
  vector maths), tested against `numpy_ref` and furuta_jax to 1e-9. The issue's 3.6 s program
  must have been vectorised: the scalar one takes about 15 s for the 32 x 32 map at RK4 5e-5, the
  SIMD one about 3 s. furuta-jax's warm 32 x 32 map went from 4.4 s in the last round to 2.91 s
  in the run above, 7 ms more than the SIMD program's best (medians 3.18 s against 2.99 s; 3.4-3.7 s
  in other runs of this round, so the target is missed by a hair to 25 % depending on the run): tracing is shorter
  without the Pade `expm`, and the step-size rule's limit is now stored beside the persistent
  compilation cache (`furuta_jax.sim.step_checks.step_limit`, keyed by the inputs' values and a digest
  of the package's source and the JAX version), which removes the 0.35 s `MapSpec.validate` spent
  tracing the closed-loop Jacobian (0.004 s when stored). What remains: importing JAX (1.2 s, the
  floor of any furuta-jax process), tracing and lowering the map program (about 0.5 s; the cache
  skips only XLA compilation), loading the compiled program (about 0.45 s), and 0.7 s on the run,
  files and figure (importing matplotlib is 0.4-0.5 s of it). Not done: exporting the traced
  program (`jax.export`) to skip tracing on a second run: it needs the `flatbuffers` package for
  its serialisation (another runtime dependency) for at most about 0.4 s.
  Importing matplotlib on a background thread made the command slower (GIL), so it was dropped.
- **GPU.** The benchmark blocks are sized by platform (`workload.default_block`: 1024 per vmapped
  block on CPU, the whole share on a GPU), the map's chunks already were
  (`DEFAULT_CHUNK_ACCELERATOR`), and each task records its devices (platform, kind, count). The
  small-loop option is an XLA:CPU one. No GPU was available to this work: the suite was not run
  on one, and the 1,000,000-point GPU map was not recorded."""

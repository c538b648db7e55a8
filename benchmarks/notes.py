"""The prose of BENCHMARKS.md; the numbers come from the stored results
(``benchmarks/results.json``, ``benchmarks/results_latency.json``). ``python -m benchmarks.report``
renders the page from both and from these notes."""

INTRO = """\
Produced by `python -m benchmarks.run` on {cpu}, {cores} cores, JAX {jax}, started
{started}, {wall:.1f} min in all. Load average {la0} at the start and {la1} at the end: the
machine is shared, so absolute times are noisy; every comparison below is a ratio of figures
measured in the same run, one task after the other, each in a fresh process. Times are medians
with (min-max) over repetitions. `benchmarks/results.json` holds every number.

Workloads: the NDO-SMC with the paper's printed gains (p2 = 28000), the paper's varied plant
(+50 % m2, +10 % l1, l2, +5 % J1, J2), disturbances on, float64 unless stated. *Fast* is
`SimConfig.fast()`: Lawson RK4 at dt = 1e-3 s. *Reference* is plain RK4 at dt = 5e-5 s (the
step the printed gains need), *fine* RK4 at dt = 1e-5 s. The default map is the one of
`furuta-jax map`: 128 x 128 initial states over phi1(0) in [-pi, pi], phi2(0) in [-pi/2, pi/2],
10 s. "Devices" is the number of XLA host devices (`--xla_force_host_platform_device_count`,
the batch sharded with `shard_map`); numba uses one thread per core."""

TARGET_NOTES = """\
How the targets are measured:

- *Step size*: the fast setting against the fine reference, Table 1 (16 metrics) and the map
  labels on a 16 x 16 sub-grid (every 8th point of each axis) of the default map.
- *Throughput*: trajectory-seconds simulated per second on the default map workload, furuta-jax at
  its fast setting over all devices against numba at the reference step over all cores (the same
  map, numba on a 32 x 32 sub-grid, every 4th point, run alternately with furuta-jax in one process).
- *Time to map*: wall time of the whole map in a fresh process, compilation included, against the
  numba estimate (median, its compile time not counted); labels compared on the 32 x 32 sub-grid.
- *Gradients*: 64 rollouts of 20 s through `rollout` under `jax.value_and_grad`.
- *Compilation*: trace + XLA compile of `simulate` and `simulate_batch` in a fresh process."""

THROUGHPUT = """\
Short horizons (all trajectories stay alive, so every implementation does the same work per
step). *ns per trajectory-step* is wall time / (N x steps); *traj x sim-s per s* = N x simulated
seconds / wall time, the figure that counts the step-size lever; the last column divides it by
numba's at the same N (numba runs RK4 at the reference step, as it must with the printed gains)."""

SCIPY = """\
`solve_ivp` on the same closed-loop right-hand side (`closed_loop_rhs`, jitted, with its jitted
Jacobian for the implicit methods), rtol 1e-8, atol 1e-10, IC-(1), IC-(2) and (-1, 0, 0.8, 0);
the explicit RK45 is throttled by the observer pole at -28000 rad/s."""

ACCURACY = """\
Table 1 of the NDO-SMC (IC-(1), IC-(2), varied plant, disturbances, {T:g} s): ITSE shown, the
change is the largest relative change over all 16 metrics (IAE, ITAE, ISE, ITSE of phi1, phi2,
both ICs) against the fine reference."""

REFERENCE_CHECK = """\
The NumPy and numba references against furuta-jax (RK4 at the reference step, {t:g} s, eight
initial states of which some diverge, disturbance on and off; numba also over the whole Table 1
horizon):"""

MAP = """\
Time to map, in a fresh process: `jax.jit(shard_map(...)).lower(...).compile()` of the whole map
(*compile*), then its first run until the labels are on the host; imports not counted. Each
device runs its half of the grid in vmapped blocks of 1024 (`lax.map`), with
`SimConfig(early_exit=True)`: a block stops at the end of a 2 s chunk once all its trajectories
have diverged (results unchanged; numba exits per trajectory). In the same process the
float64 map is run again, alternating with numba on a sub-grid of the same map (every 4th point,
early exit at an event, scaled to the full grid), so that both see the same machine load: *run*
is over those repetitions. numba's compile time is not counted in its favour. The fine reference
(numba, RK4 at 1e-5) runs every 8th point."""

BASELINE = """\
`simulate_batch` of the simulator as it was before the hot-loop changes listed at the end of
this section (`furuta_jax/sim/simulation.py` of commit 7090c07: flat state vector, libm `pow`, straight-line RK4 stages) against the current one,
same workload, one device, each in its own process. The metrics column compares the first
trajectory's 8 metrics of the two versions."""

GRAD = """\
Objective: the mean over rollouts of ITSE(phi1) + ITSE(phi2) (fast setting), a function of the
NdoSmc leaves p, c1, c2, gamma, built on `furuta_jax.rollout` (`benchmarks/tasks.py`). Peak RSS is
the process's `ru_maxrss` after the case (each checkpoint setting in its own process, cases in
order, so a later row includes the earlier ones). Without checkpointing, 64 rollouts are run over
1 s only: the stored residuals grow with the horizon (about 20x that at 20 s)."""

COMPILE = """\
In a fresh process: the first call of `simulate` (IC-(1), 20 s) and `simulate_batch` (64 ICs),
and `jax.jit(...).lower().compile()` of the same programs, which separates tracing from XLA."""

CLOSING = """\
### What changed in the hot loop, what was tried, what is left

The closed-loop step (`furuta_jax/sim/simulation.py`, `_linalg.py`, `dynamics.py`, `NdoSmc`):

- **Unstacked state.** The integrator carries the closed-loop state as a tuple of scalars; under
  `vmap` each component is a contiguous (N,) array (structure of arrays) instead of columns of
  an (N, 17) array built with slices, concatenates and transposes.
- **Stage loop.** The four RK4 stages run as the iterations of a 4-trip loop whose body evaluates
  the right-hand side once. XLA:CPU has no multi-output fusion: in a straight-line step every
  stage value feeding several state components was recomputed inside each component's kernel
  (about 4x redundant arithmetic), and four inlined right-hand sides compiled 3-4x slower.
- **Disturbance table.** The disturbance sines depend on t only, but were fused into every
  per-trajectory kernel (90 sine evaluations per trajectory-step); they are now computed for a
  whole chunk of steps up front.
- **Vectorised transcendentals.** XLA:CPU evaluates float64 sin, cos and pow one element at a
  time through libm (11-25 ns each). `_linalg.sincos` is the fdlibm algorithm written in array
  operations (at most 2 ulp from libm, exact derivatives, tested); `safe_power` uses
  exp(gamma log|x|), whose exp is vectorised.
- **Lawson structure.** exp(L dt/2) and exp(L dt) are block-diagonal per observer channel (exact
  zeros, tested), so the off-block products are skipped (`NdoSmc.linear_blocks`); the running
  integrals are quadratures, accumulated but kept out of the stage inputs.
- **Early exit (opt-in).** `SimConfig(early_exit=True)` runs the chunks in a `while_loop` that
  stops once the trajectory, under `vmap` every trajectory of the batch, has had its event; in the
  map, blocks of initial states that all diverge stop after the first chunk (forward only: reverse
  mode needs the `scan`). `furuta-jax map` can pass it; the map figures here use it.

Statuses and metrics are unchanged (float64: within 1e-12 relative on a golden set of 24 initial
states x 4 controller settings x both solvers; the test suite passes). The public API is the
same; `Disturbance` gained `waves`/`from_waves`, `SimConfig`, `simulate`, `simulate_batch`,
`rollout`, `closed_loop_rhs` are unchanged.

Tried and dropped: `lax.optimization_barrier` to stop the re-evaluation (XLA:CPU removes it
before fusion); packing the stage accumulators into one array (no gain); unrolling the stage loop
(forward about the same, compile and gradient much worse); XLA flags (the old fusion emitters:
1.7x slower; `--xla_cpu_prefer_vector_width=512`: about 10 % faster, left to the user; fast-math:
changes results).

Where the factors of the throughput and time-to-map targets come from: at the same step (plain RK4, dt = 5e-5, float64,
both cores) furuta-jax and numba are about on par per trajectory-step (see the RK4 rows of the
throughput table: 1.0x at N = 8192, 0.85x at N = 1024, in this run). The 10-20x of the targets is
the step-size lever (20x fewer steps at dt = 1e-3, each about 1.2x the cost of an RK4 step),
which keeps Table 1 within 1e-5 and every map label of the fine reference. On the same machine
earlier the same day, under heavier load from other jobs, numba ran about 2.5x slower per step
than in this run while furuta-jax changed less, so the ratios move with the load; they are
measured in alternation (map) or back to back (throughput) for that reason.

Left, and why:

- **Single trajectories are slower than before** (see the before/after table, N = 1): the
  unstacked state and the stage loop run about 180 small XLA kernels per step, and at N = 1 each
  costs a fixed 100-150 ns of XLA:CPU runtime; the old flat state needed about 60. From N of a few
  dozen on, the new step is faster, and batches are the intended use (`simulate_batch`, maps,
  tuning); a flat single-trajectory path was not added, to keep one implementation.
- **Distance to the machine's limit.** The best batched step (RK4, float64, both cores, about
  140 ns per trajectory-step) is about 10x a hand-vectorised C loop (13 ns): each
  stage still materialises some 30 arrays through memory, where a C loop keeps the state in
  registers; XLA:CPU cannot fuse a whole step into one kernel.
- **Gradients (the gradient target, missed by about 1.6x).** `value_and_grad` costs about 6x the forward
  pass, not 4x (4x-4.4x for a single rollout); memory is bounded (under 1 GB for 64 rollouts of
  20 s, against 2 GB allowed). Chunk checkpointing re-runs the forward once, and
  the reverse pass of a step runs about 3x as many XLA kernels as its forward (transposed
  operations, the stage loop's residual stacks); at 64 rollouts the per-kernel runtime dominates
  (a profile put about 40 % of the backward in XLA:CPU's thunk executor and 10 % in page faults of
  per-call buffers). Tried: checkpointing each step instead of each chunk (about 10x), chunks of
  200 steps (slower, less memory), an unrolled stage loop (about 14x), forward mode over the 7
  gains with `jacfwd` (about 14x)."""


LATENCY = """\
### What changed, what was tried

- **Loops compiled as one function.** XLA:CPU runs each fused kernel of a loop body as a separate
  task (about 180 per closed-loop step, each at a fixed cost of the order of 0.1 us), which is
  what a single trajectory paid. Its small-loop hoisting pass compiles a `while` loop whose
  iteration touches fewer bytes than a threshold (backend option
  `xla_cpu_small_while_loop_byte_threshold`, default 1024) into one native function;
  `furuta_jax.cli.xla_setup.enable_fast_loops` raises it to 1e9 before JAX starts (the `furuta-jax`
  command and the benchmarks do; `FURUTA_JAX_FAST_LOOPS=0` turns it off), so the whole time loop
  becomes one function. Results are unchanged to rounding (test: statuses equal, metrics within
  1e-12 relative, `tests/test_fast_loops.py`). It is a process-wide XLA flag; since the scale
  section's change `import furuta_jax` sets it too, when JAX's backend has not started yet.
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
- **reproduce (the 20 s target, met).** Earlier changes removed host-side JAX operations
  that each compiled a small program (228 XLA compilations in a cold run, 50 after), started each
  batched call as soon as its inputs were checked and drew Table 1's figures while the other calls
  ran: 24 s cold and 16 s warm (see [History](#history)). What was left was about 39 s of CPU for
  2 cores: 7 simulation programs at 1-3 s of XLA compilation each (2-5 s side by side), 4-7 step
  checks at 0.3-1.3 s each, about 5 s of figures. Then:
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
  Measured: the table above (18.6 s cold, 11.3 s warm; 17.9 s and 12.4 s in an earlier run of the same code); `experiments.reproduce_timing` 16.2 s cold
  with 25.5 s of CPU (was 23.8 s and 38.6 s), 10.8 s warm; ad-hoc cold runs 16-21 s depending on
  the other jobs on the machine. The RK4 reference (`--reference`) takes 29 s.
- **Small batches (the batch-of-8 target, missed).** With the loop compiled as one function, a batch of 8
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
- **Gradients (the 4x target, missed).** The option made `value_and_grad` faster but the forward pass
  faster still. Changes since: checkpointing every 100 steps instead of 2000 (now the `tune`
  default; the losses do not depend on it, tested), the batch-level loops, and with
  `SimConfig.checkpoint` each step rematerialised from its carry (`jax.checkpoint` with
  `nothing_saveable` around the step, inside the checkpointed chunk), so the backward pass reads
  one step's intermediates at a time instead of a chunk's: about 6x the forward pass and under
  0.6 GB in the table above (11.8x in an earlier version, 6.5x before the small-loop option). Tried: no
  checkpointing (2.9 s, 2.5 GB: memory-bound); chunks of 20-200 steps (all about 7x before the
  per-step rematerialisation); the per-step rematerialisation without the chunk-level checkpoint
  (one forward recomputation fewer in theory; 1.27-1.32 s against 1.23 s, alternated in one
  process: no gain); the gains broadcast to the lanes before the loop, so that the backward pass
  accumulates per-lane cotangents instead of reducing over the lanes at every step (slower: 2.1 s
  against 1.6 s side by side); forward mode over the 7 gains (`--grad-mode forward`: 16x). So the
  reverse pass of the step itself is what costs; a hand-written adjoint of the Lawson step was not
  attempted.
- **Per step against numba and C.** The per-step row of the table: furuta-jax's Lawson step
  for one trajectory is within about 1.1-1.6x of numba's and the scalar C loop's; at N = 1024 it is
  at or below numba's per trajectory-step, and about 4x the AVX-512 C loop's (which holds 8 lanes in
  registers; XLA's fused loops store each intermediate array). numba's figures moved most with the
  load, so these ratios are not stable numbers; the programs ran one after the other.
- **numba's Lawson step.** `benchmarks/numba_ref.py` runs the same Lawson RK4 step (propagators
  exp(L dt/2), exp(L dt) per observer channel; agreement with furuta_jax to 1e-9 relative is a
  test), so the per-step distance to a compiled loop is like-for-like.
- **C reference.** `benchmarks/c_ref/furuta_ref.c` is the same closed loop in
  C99 + OpenMP, one trajectory per iteration (*scalar*) or 8 per AVX-512 vector (*SIMD*, glibc's
  vector maths), tested against `numpy_ref` and furuta_jax to 1e-9. A C program that does the
  32 x 32 map at RK4 5e-5 s in 3.6 s must be vectorised: the scalar one takes about 15 s, the
  SIMD one about 3 s. furuta-jax's warm 32 x 32 map went from 4.4 s in an earlier version to 2.91 s
  in the run above, 7 ms more than the SIMD program's best (medians 3.18 s against 2.99 s; 3.4-3.7 s
  in other runs of the same code, so the target is missed by a hair to 25 % depending on the run): tracing is shorter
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
  small-loop option is an XLA:CPU one. No GPU was available for these measurements: the suite
  has not been run on one, and there is no recorded 1,000,000-point map on a GPU."""


OVERVIEW = """\
Two suites measure furuta-jax, each task in a fresh process, one after the other on the same
machine, so that the figures of one run can be compared as ratios:

- [Latency](#latency-one-trajectory-a-command-from-a-cold-start-the-maps-step-gradients-before-and-after)
  (`python -m benchmarks.latency`, results in `benchmarks/results_latency.json`): how long a user
  waits. One 20 s trajectory and small batches, the default map at the step the step-size rule
  allows, gradients of 64 rollouts, a small map end to end next to a C reference, and
  `furuta-jax reproduce` from a cold start, each against an earlier version of the code.
- [Throughput and accuracy](#throughput-and-accuracy) (`python -m benchmarks.run`, results in
  `benchmarks/results.json`, numba from the `bench` extra): forward throughput against NumPy and
  numba references of the same equations, scipy `solve_ivp`, gradient cost and memory, compile
  time and retracing, and the accuracy of every fast setting against RK4 at dt = 1e-5 s.
- [Scale](#scale-the-gradients-schedule-the-step-a-million-initial-states-devices)
  (`benchmarks/grad_schedule.py`, `benchmarks/step_variants.py`, `benchmarks/scale.py`, results in
  `benchmarks/results_scale.json`; `python -m benchmarks.gpu` on an accelerator, results in
  `benchmarks/results_device_<platform>.json`): the gradient's checkpoint schedule, variants of the
  step, a million initial states, and the device script's rows next to the CPU's.

This page is written by `python -m benchmarks.report` from those files and the notes in
`benchmarks/notes.py` (each suite calls it when it finishes); a test checks that the stored results
give this page exactly. `benchmarks/c_ref/furuta_ref.c` is the C reference: the same closed loop
(RK4 or Lawson RK4, one trajectory per OpenMP iteration or 8 per SIMD vector), which
`benchmarks.c_ref` builds with `cc -O3 -march=native -fopenmp` (cached, rebuilt when the source
changes)."""


HISTORY = """\
## History

Earlier measurements, kept for comparison (2-core shared machine, wall times; the sections above
hold the latest runs).

| what | measured | code and setting |
|---|---|---|
| `furuta-jax reproduce`, cold start / warm compilation cache | 86-112 s | 30 simulations, before they were batched |
| | 32 s / 23 s | 74 simulations, batched (`/usr/bin/time furuta-jax reproduce --no-progress`) |
| | 24 s / 16 s | 74 simulations as 7 compiled programs |
| | 18.6 s / 11.3 s | 74 simulations as 4 programs (`furuta_jax.controllers.Switched`), latency suite, load average about 1-2 |
| | 16.2 s (25.5 s of CPU) / 10.8 s | the same code, `python -m experiments.reproduce_timing` (`experiments/results/reproduce_timing.json`) |
| default 128 x 128 map, NDO-SMC, both cores, compilation included | 28 s | `furuta-jax map`, dt = 1e-2 s by the step-size rule, on a loaded machine (about 8 s of it simulation) |
| | 10.4 s cold / 8.6 s warm | `furuta-jax map`, before the batch-level time loops (idle machine) |
| | 8.4 s cold / 6.9 s warm | `furuta-jax map`, with the batch-level time loops (idle machine) |

"Cold" is a fresh process with an empty persistent compilation cache (every program traced and
compiled); "warm" is a second run with the cache the first one filled (`~/.cache/furuta-jax/xla`)."""

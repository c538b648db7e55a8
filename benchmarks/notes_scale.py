"""The prose of BENCHMARKS.md's scale section (``benchmarks.report_scale``)."""

SCALE = """\
What changed, what was tried, and how it was measured (the tables below are rendered from
`benchmarks/results_scale.json`; the machine had 2 cores shared with several other jobs, load
averages of 20 to 30 during these runs, so wall times are inflated several times over and every
figure is an upper bound; CPU seconds of the process are given next to them where the load
distorts the wall time most):

- **Gradients: the kept values read by their derivatives, one propagator product a step in place of
  one per stage (64 x 20 s from Python, `benchmarks/grad_schedule.py`: four runs while it was built, 3.82x /
  3.27x / 4.27x / 3.60x of CPU at load 1.0-1.1 (the 3.60x run: 0.124 / 0.446 s, peak RSS 490 MB);
  two runs on the idle machine after the merge, 4.48x (0.131 / 0.587 s) and 4.58x (0.115 / 0.527 s,
  load 0.8-1.0, the table below), while chunks of 25 and 100 steps in the same runs gave 3.42x-3.86x
  and 3.81x-4.24x. The machine's speed drifted by up to 2x within a run, so no single figure is
  firm: the 4x target is met in some runs and not in others, so it is not met reliably).** (1) The stage's re-run in the backward pass
  computed sin, cos and the law's exp again although they were named kept: exp's derivative (and
  the custom derivative of `sincos`) reads the primitive's own output, while the name sat on a
  copy. The names now sit inside the custom derivatives of `linalg.sincos` and of the power
  (`controllers.base.safe_power`, a `jax.custom_jvp`: d/dx = gamma y / x, d/dgamma = y log x, from
  the named y and log), so the re-run reads them (tested on the jaxprs); the forward program is the
  same HLO text. (2) Lawson RK4 forms the controller block's F k1 + 2 H k2 + 2 H k3 + k4 as
  H (H k1 + 2 k2 + 2 k3) + k4: H k1 is the next stage input's product already and one product by H
  after the stage loop replaces the product by Q[s] in every stage (7 propagator products a step
  instead of 10: fewer cotangent reductions over the lanes). Results move by rounding (64 x 20 s:
  metrics within 5.5e-16 relative, final states 2.9e-14, labels equal; the gradient within 2e-13).
  Measured ad-hoc in one process per pair, the two codes compiled side by side and timed
  alternately (least of 12, CPU s, load 0.8-1.0): (1) `value_and_grad` 0.580 -> 0.501 and 0.509 ->
  0.490, forward 0.120 / 0.123 and 0.124 / 0.129 (one program: noise); (2) 0.541 -> 0.469, forward
  0.121 -> 0.119. `benchmarks/grad_schedule.py` now alternates the forward and gradient calls (the
  least of each): timed one after the other, a drift of the machine's speed went into the ratio.
  Tried: chunks of 10 / 20 / 25 / 100 steps against the default 50 in one process, alternated
  (3.89x / 3.88x / 3.99x / 3.83x against 3.85x: no change to the rule).
- **Gradients: components read with one split, the stage's costly values kept (4x target met: on the
  idle machine 3.61x of CPU from Python, where `import furuta_jax` now sets the loop options, and 3.65x
  with the command's; 4.2x-4.6x -> 3.6x-3.8x of CPU, 3.8x-4.1x wall at loads of 4-10 while it was
  built).** Rerun on the idle machine after the merge (load 0.7-1.0, the tables below, one run each):
  from Python forward 0.138 s, `value_and_grad` 0.50 s of CPU (**3.61x**, wall the same; *before*,
  d0d1249 without the options it did not set then, 5.34x at 0.50 / 2.67 s), peak RSS 488 MB; with the
  command's options 0.139 / 0.508 s (**3.65x**; before 0.193 / 0.606 s, 3.14x: that run's forward
  pass of the old code was slower, its gradient too), chunks of 25 steps 3.73x, 100 steps 3.33x.
  Measured again a session later (idle, load 0.9-1.0; the table below from Python): 0.134 / 0.488 s,
  **3.64x**, 486 MB. Two changes, both
  in the differentiation path (the forward pass computes the same values in the same order; its
  compiled program has the same 109 kernels): (1) the state, the observer's state, its gains and
  the plant's state inside the dynamics are read with one `lax.split` each
  (`furuta_jax._internal.linalg.parts`, used by `dot`, `_dynamics`, `observer_rhs`) instead of by
  index: reverse mode transposed each indexed read to a pad to the vector's length plus a sum (the
  optimized HLO of a stage's backward pass had 44 pads of (4, 64) of its 175 kernels), now one
  concatenate per vector (2 pads left, 136 kernels); (2) the stage's `jax.checkpoint` keeps the
  values named in `furuta_jax._internal.remat` (sin and cos of the pendulum angle, the log and the
  power of the law's `|sigma|^gamma`; `save_only_these_names`) and re-runs the rest. Measured with
  `benchmarks/grad_schedule.py` at 64 x 20 s, one core, before = main at d0d1249 in its own process
  just before, CPU seconds (the machine shared, load 4.2-10.6 during these runs; wall times
  inflated and noisy): with the command's options forward 0.13 s, `value_and_grad` 0.54 -> 0.49 s
  (the table below, the last of five runs, load 4.3: **4.23x -> 3.74x** of CPU, 4.30x -> 3.78x wall;
  the runs before at loads of 8-10: 4.33x -> 3.64x (wall 4.12x -> 3.94x), 4.64x -> 3.70x (wall
  5.23x -> 4.05x), 4.61x -> 3.77x; one more at load 4.3 had *before*'s forward pass inflated to
  0.172 s, 2.98x -> 3.64x, not kept), chunks of 25 steps 3.68x-3.71x, of 100 steps (`tune`'s
  setting) 3.60x-4.14x, each step re-run too 4.93x-5.02x; peak RSS ~480-525 MB; from
  Python without options forward 0.39-0.40 s, 2.46 -> 2.11 s (**6.17x -> 5.36x**; earlier run 5.94x ->
  5.52x), chunks of 25 / 100 steps 5.10x / 5.09x, peak RSS 770-850 MB (the compiler's mostly). The
  gradients are the same to the last printed digit (15 significant) before and after.
  Tried and not kept (64 x 20 s, the command's options, CPU ratio, ad-hoc, one run each, load 3-9):
  chunk length before these changes, 10 / 16 / 20 / 25 / 32 / 40 / 50 / 80 / 100 steps: 4.34 /
  4.25 / 4.36 / 4.21 / 4.26 / 4.35 / 4.28 / 4.24 / 4.55 (no change to the rule); stage checkpoint
  policies before (1): none (whole re-run) 4.38, no stage checkpoint 5.24,
  `dots_with_no_batch_dims_saveable` 4.54 (there are no dots), sin/cos kept 4.24, sin/cos/log/power
  4.12, those and the accelerations 4.24. Where the rest goes: the gradient in c1, c2, gamma
  alone costs 3.47x, with the observer gains p 4.31x: p reaches every stage through the Lawson
  propagators and the observer, shared by the lanes, so each use of one of their entries is a
  reduction over the 64 lanes in the backward pass (29 per stage, each a product kernel and a
  reduce-window; with the propagators' cotangent cut, a timing experiment only, 3.72x). Removing
  those reductions did not pay: the gains or propagators copied to each lane before the loop
  (8.7x-9.1x: per-lane (64, 4, 4) slices and pads), per step (6.9x-10.1x), the propagators' entries
  as scalars shared (4.21x, no gain), per lane before the loop (4.46x) or per step (4.74x), or as
  one vector per lane (4.85x, and the forward pass 1.15x slower): XLA:CPU gives each accumulated
  per-lane cotangent its own kernel, which costs what the reduction did; a tangent rule
  (`jax.custom_jvp`) of the matrix-vector product whose matrix part is one `matmul` (11.2x: a dot
  kernel per product) or one broadcast product and sum (6.1x). A hand-written adjoint
  (`jax.custom_vjp`) was not built (forward mode through `rollout` would fail). Tests:
  `tests/test_gradient_observer_gains.py` (the gradient in p and gamma against forward mode to
  1e-9 and central differences, through `rollout` and `rollout_batch`, the torque limit active),
  with `tests/test_gradient_routes.py` and `tests/test_gradient_schedule.py` unchanged and passing.
- **Gradients: each Runge-Kutta stage re-run in its own backward pass, one split per state vector
  (4x target still missed: 5.4x-5.9x from Python, 4.3x-4.5x with the command's loop option).** The time loop
  runs as a scan over chunks whose body is a `jax.checkpoint` (built in earlier: the gradient keeps
  one carry per chunk and re-runs a chunk when its backward pass comes; the chunk is
  `SimConfig.block_steps()`, a divisor of the steps near 0.35 sqrt(steps), 50 steps at 20 s). Two
  changes, both in the differentiation path (the forward pass is the same program): (1) the body
  of the four-stage loop (`solvers.base._stage_loop`) is a `jax.checkpoint` too: a stage keeps
  only its input carry and is re-run inside its own backward pass, instead of writing its
  right-hand side's intermediates out for the backward pass to read back (without multi-output
  fusion on XLA:CPU each stored intermediate is a kernel of its own, and a kernel costs ~0.1 us
  whatever its 64 lanes hold); (2) `sim.closed_loop.unstack` splits a vector with one `lax.split`
  (transposed: one concatenate) instead of reading its components one by one (each read
  transposed to a pad to the vector's length and a sum).
  The tables below are the last run, on a nearly idle machine (load ~1, each code in a fresh
  process, one core); a run just before it gave the ranges' other ends. `value_and_grad` at
  64 x 20 s takes 2.29 -> 2.17 s of CPU from Python (1.98 s in the run before: **6.2x -> 5.4x-5.9x**
  the forward pass; 8.7 -> 4.8 MB of XLA temporaries, peak RSS ~840 MB of a fresh process, most of
  it the compiler's) and 1.03 -> 0.77 s with the `furuta-jax` command's XLA:CPU loop option
  (0.81 s before: **5.8x -> 4.3x-4.5x**, peak RSS ~560 MB). Earlier runs at loads of 7-15 (CPU
  seconds; forward-pass CPU times varied by 0.37-0.47 s between rows): (1) alone 2.92 -> 2.41 s
  and 1.37 -> 0.87 s; (1) + (2) 3.14 -> 2.33 s and 1.13 -> 0.91 s. Chunks of 25 / 50 / 100 steps:
  2.49 / 2.41 / 2.37 s under load; 50 / 100 idle: 2.17 / 1.92 s and 1.99 / 1.98 s from Python,
  0.77 / 0.84 s and 0.81 / 0.85 s with the loop option: within the run-to-run spread, so the
  schedule's factor stays at 0.35.
  `tune` now runs its chunks re-run without also re-running each step (`checkpoint=True`, its
  setting before, 1.2x-1.4x slower in every run): 0.97-1.04 -> 0.84 s of CPU per gradient idle with
  the loop option (chunks of 100), 1.03-1.06 -> 0.76-0.85 s under load; 585 -> ~565 MB.
  Tried and not kept (64 x 2 s, ad-hoc, CPU time, load 7-10): the stages written out instead of a
  loop (the forward pass 1.5x faster, the gradient's backward pass 1.4x slower, with or without a
  checkpoint per stage); re-running only the right-hand side of a stage (less gain than the whole
  stage); `prevent_cse=False` (no gain); one carry kept per step and each step re-run, without
  chunk re-runs (256 MB of carries at 20 s: 6.5x against 6.0x); the controller broadcast to the
  lanes so that no per-step reduction over lanes remains (7.5x against 5.4x); the stage selects
  written as arithmetic (5.3x against 5.7x, within the noise, and it would change the step
  itself); forward mode (`jax.jacfwd`, 5 directions: 8.9x). Where the rest goes (the compiled
  program at 0.2 s, before (2)): per step the forward pass runs ~260 kernels, the backward pass
  ~1,570, of which ~850 are the four transposed stages (~190 fusions each, a quarter of them pads
  and sums of cotangents) and ~300 the re-run step. A hand-written adjoint (`jax.custom_vjp`) was
  not built: it would make forward mode through `rollout` an error (`jax.jacfwd`, `--grad-mode
  forward`, the tests that use it). The gradients equal forward mode's to 1e-9 and central
  differences through `rollout` and `rollout_batch`, NDO-SMC and LQR, with the torque limit
  active (`tests/test_gradient_routes.py`), and the other schedules' to 1e-12
  (`tests/test_gradient_schedule.py`).
  Rerun on the idle machine after merging the step's XLA options (load 0.6-1.2; the tables below):
  from Python 0.64 s forward, 3.56 s `value_and_grad` of CPU (**5.6x**; before 7.2x in the same run),
  peak RSS 830 MB; with the command's options 0.195 s and 0.853 s (**4.4x**; before 5.1x), 500 MB;
  chunks of 25 steps 4.1x, 100 steps 4.5x, each step re-run too 5.8x. **The 4x target is still
  missed** on both routes; the memory target (<= 1 GB) is met. From Python, without the command's
  options, the forward pass itself was 3.3x slower; `import furuta_jax` now sets them (next items).
- **The step: 144 -> 115 ns of CPU per trajectory-step at N = 1024 by default, 71 ns with
  `FURUTA_JAX_FUSION=1` (target 85 ns, 2x C: met with it); a batch of 8 at 1.9x one trajectory's
  CPU time (was 3.9x; target 2x: met in CPU time, 2.3x in wall time at a load of 15).** The
  optimized HLO of the step (`jax.jit(...).lower(...).compile().as_text()`) showed why the step
  cost 4-5x the C program's: XLA:CPU fuses a value's producers into every kernel that reads it, so
  each of the ~30 kernels of a stage recomputed the shared parts (sin/cos twice per stage, the
  dynamics once per state component): about 9,100 element operations per trajectory-step, against
  about 2,300 once each value is computed once. What changed, all in `furuta_jax.cli.xla_setup` (the XLA
  options the `furuta-jax` command sets before JAX starts) and the solvers' stage loop:
  - *Kernels' lane loops not unrolled* (`xla_cpu_disable_loop_unrolling`) and *512-bit vectors*
    (`--xla_cpu_prefer_vector_width=512`, AVX-512 CPUs; ignored elsewhere), for every command: 1.25x
    at N = 1024, 2.3x at N = 8, bit-identical metrics in this run; the gradient program compiled in
    about half the time and ran 1.5x faster (64 x 2 s, ad-hoc, two runs each: 81-193 s -> 33-43 s to
    the first gradient, CPU time per call 0.110-0.117 s -> 0.071-0.072 s, load 8-11), and the 32 x 32 map from a fresh process
    with an empty cache took 6.9-7.7 s of user CPU against 8.1-8.2 s (two runs each, load 16-17).
  - *Multi-output fusion* (`xla_cpu_use_multi_output_fusion`, an XLA:CPU option that only
    `$XLA_FLAGS` can set, once per process) computes a shared value once, in a kernel with several
    outputs; with it the solvers write the four stages out as straight-line code
    (`furuta_jax._internal.xla_options.multi_output_fusion`), so the whole step fuses into about 100
    kernels and 2,300 operations: 71 ns. Both forms come from the same code and agree to 1e-12
    (`tests/test_stage_forms.py` traces both in one process; `tests/test_fast_loops.py` runs the
    straight-line form under the option in a fresh process against the loop; 2.9e-15 here). It is not the default: each program compiles
    longer (from a cold cache the default 128 x 128 map took 9.4-10.1 s of user CPU against 8.7-8.8 s
    without it, the 32 x 32 map 8.6-10.2 s against 7.4-8.7 s; two runs each, load 10-16), small batches run slower (150 against 100 ns at N = 8), and gradients through such a
    program ran about 4x slower (64 x 1 s, ad-hoc; the HLO of its forward pass stores the stages'
    residuals through some 130 unfused in-place updates per stage, which may be the cause: not
    looked into further), so `tune` and `identify` never turn it on. It pays for large
    maps and long batches (`FURUTA_JAX_FUSION=1 furuta-jax map --grid 1024 ...`): from a cold cache,
    one run each at a load of 7-10, `--grid 256` took 12.4 s of user CPU against 13.2 s without it,
    `--grid 512` 28.2 s against 34.2 s (45.7 s against 55.5 s wall); the 512 x 512 map's 262,144
    labels were all equal, its ITSE within 2e-11 and final states within 2e-10 relative (rounding
    differences grown over 10 s).
  - Tried and dropped: the stage loop under multi-output fusion (128 ns: the loop's carries and
    dynamic indexing cost what the fusion saves); straight-line stages without it (163-180 ns: the
    recomputation); materialising shared values by dividing them by a run-time 1.0 so that XLA
    will not duplicate them (131 ns: not enough of them); `xla_cpu_flatten_after_fusion`,
    `xla_cpu_disable_tiled_emitter`, the old fusion emitters (no gain or slower); the time loop
    unrolled by 2 (`fori_loop(unroll=2)`: 124 against 104 ns at N = 8, compiles 1.5x longer). Not
    tried: the state as one (N, 12) array, a Pallas kernel (CPU Pallas runs interpreted), float32
    storage.
  The C program's Lawson step ran in the same run, pinned to the same core; its wall time (89 ns at
  this load, 29 ns on this machine at a load of 1.2 earlier that day, 42.1 ns on the Xeon of the
  latency section) is inflated by the load as the JAX wall times are, so the wall-to-wall ratio is
  the figure to compare; CPU time is the figure the load inflates least.
  Rerun on the idle machine after the merge (load 0.5-0.9, `python -m benchmarks.step_variants`, three
  runs one after the other; the table below is the third): at N = 1024 the default step took 121 / 118
  / 184 ns of CPU (before: 198 / 255 / 181), the fusion form 119 / 75 / 76 ns, the C SIMD step 48 /
  42 / 49 ns wall. The fusion form is within 2x of the C program in the two runs of 1000 steps (1.8x,
  1.55x) and not in the run of 200 steps (2.5x); the default is 2.5x-3.8x: **the 2x target is met with
  `FURUTA_JAX_FUSION=1` only, and not by default**. The batch of 8 cost 2.00 / 1.92 / 1.90x one
  trajectory by default (3.6-4.2x before): **met**, by a small margin. Run-to-run spread on this
  shared host is up to 1.5x for the same program, so single figures are upper bounds.
- **The fast step is the default route (met by default: 66-69 ns of CPU per trajectory-step at
  N = 1024, 1.1-1.2x the C SIMD program's wall time in the same run at a load of 5-6; idle, 71 ns
  against 42.6 ns, 1.67x; the batch of 8 at 1.9-2.0x one trajectory).** Rerun on the idle machine
  after the merge (load 0.5-3.3, `python -m benchmarks.step_variants`, 200 steps, the table below):
  the large-batch (fused) route 71.1 ns of CPU from Python and 71.9 ns from the command, C SIMD
  42.6 ns wall: **1.67x / 1.69x**; the loop form (differentiated or small batches) 115 ns (2.7x);
  before, from Python, 163 ns. The batch of 8: 1.91x one trajectory from Python, 2.02x from the
  command (at the line; 1.65x-2.16x in the runs while it was built). **Measured again on the idle
  machine a session later** (the table below is the second of two runs, load 1.0-1.9, the code
  unchanged on this path): the fused step 66.7 / 62.6 ns of CPU from Python, 71.1 / 65.9 ns from the
  command, but the C SIMD program, in the same runs, 31.6 / 29.7 ns (42.6 ns before): **2.1x-2.2x,
  over the 2x line, under the 85 ns target**; the loop form 107 / 102 ns; the batch of 8 1.96x /
  1.90x-1.97x. The C program's time moves by a third between runs on this machine; the package's
  by a tenth. Two changes, measured in the table below (`python -m benchmarks.step_variants
  --steps 1000`, two runs at a load of 5-6 on the shared machine, the table is the second):
  - *`import furuta_jax` sets the command's XLA:CPU options* (`enable_fast_loops()`, now in
    `furuta_jax._internal.xla_options`) when JAX's backend has not started yet; `FURUTA_JAX_FAST_LOOPS=0`
    or options already in the user's `$XLA_FLAGS` win, and after a JAX computation nothing changes
    (on CPU one warning says how to get the options).
    From Python the step at N = 1024 went from 155-157 to 106-110 ns of CPU, one trajectory from
    6.6 us to 0.4 us per step, and the gradient of 64 x 2 s through `rollout_batch` (`benchmarks/grad_schedule.py
    --t-final 2`, two runs each, load 7-8) from 0.24 s to 0.057-0.058 s of CPU per `value_and_grad`
    (forward 0.040 -> 0.013 s; 4.3-4.4x the forward pass against 5.9-6.1x): not slower, 4x faster.
    Peak RSS 790-840 -> 500-506 MB. Results: metrics within 7e-15 of the option-less run, statuses equal.
  - *Multi-output fusion per compiled program.* `jax.jit(compiler_options=...)` cannot set it: it is
    an entry of DebugOptions' `xla_backend_extra_options` map, and JAX's option overrides refuse a
    map ("not a valid message value"; `xla_cpu_use_multi_output_fusion` as a key: "no such compile
    option"). A small hook on JAX's `compiler.get_compile_options` (`furuta_jax._internal.xla_options`,
    checked once; where it cannot be installed programs compile without fusion) adds the map entry
    to the serialised compile options of the one program whose `compiler_options` carry the
    package's key, so the persistent cache keys it too. The stage form is now the solvers' static
    `stages` field (`"loop"` / `"straight"`), chosen by the caller, not read from the environment.
    The fused route (straight stages, fusion on) is taken by the programs that never differentiate:
    `simulate_batch` called with concrete inputs and the maps' batches, where the batch has at least
    64 lanes per device and 2e7 trajectory-steps per program (`FUSION_MIN_LANES`, `FUSION_MIN_WORK`).
    The switch by measurement: at N = 8 the fused step is slower (133-137 against 94-98 ns), at N = 64
    twice as fast (53-54 against 106-111); a fused program compiles 0.6-1.8 s longer at this load
    (N = 1024: 3.1 against 1.3 s from Python), about what 2e7 trajectory-steps save at 40 ns each
    (a `simulate_batch` of 1024 x 20 s; later calls of the same shapes reuse the program). Maps, end
    to end from an empty cache on the 2 cores (load 5, one run each): the default 128 x 128 map (1.6e7
    trajectory-steps: not fused) took 8.0-8.3 s unfused against 8.8-8.9 s fused, 256 x 256 (6.6e7:
    fused) 9.0 s fused against 10.3 s unfused. Gradients never take it: a program differentiated in
    the user's `grad` or `jit` sees tracers and keeps the loop form. Fusion for the whole process
    (`FURUTA_JAX_FUSION=1`, the earlier opt-in, kept) measured slower than per program in both runs
    here (93-96 ns), though its optimized HLO is the per-program one line for line (N = 256, checked
    by hand); in one process afterwards (N = 1024, 1000 steps, load 8) the two took 69.1 and 68.4 ns:
    the same program, the difference was that process's share of the core. The command's route is the Python route now (the same flags;
    the row *default, command* runs after the command's process set-up).
- **The fused step in tiles of 128 trajectories, and a float64 log that vectorises (met: N = 1024 68.3 ->
  39.1 ns of CPU per trajectory-step side by side in one process at a load of 0.5-0.8, the table *fused
  step by batch size* below, 64.3 -> 37.4 ns in a run at a load of 4-5; measured again on the idle machine with `benchmarks.step_variants`: 43.8 ns from
  Python, 43.2 ns from the command, 1.42x / 1.40x the C SIMD program's 30.9 ns in the same run; once
  more after Lawson RK4's controller block lost a product a stage (the gradient bullet above): 43.0 /
  41.8 ns against 35.1 ns, 1.23x / 1.19x, the step table).** The lead: the fused step cost 50.3 ns at N = 256 but 62.6 ns at N = 1024 (the
  table of the session before). A scan confirmed it (the fused route, one core, ad-hoc, load 0.6-1.2):
  53.4 / 51.8 / 53.7 / 66.7 / 68.0 / 76.8 / 79.0 ns of CPU at N = 64 / 128 / 256 / 512 / 1024 / 2048 /
  4096, a step between 256 and 512 lanes: each of the step's ~136 fused kernels writes its intermediates
  as (N,)-arrays that the next kernels read back, and from 512 float64 lanes on they no longer stay in
  the core's caches (48 KB L1, 1 MB L2 here). Two changes:
  - *Tiles* (`furuta_jax.sim.tiles`): a batch of the straight-line stages (the fused route:
    `simulate_batch` of a large concrete batch, the maps' chunks, sharded too) on a CPU runs as a
    `lax.map` over tiles of at most 128 lanes (a multiple of 8, as even as they can be: 1000 lanes run as
    8 tiles of 128, the last 24 copies of the batch's last lane, dropped), each tile's whole time loop
    after the other's; the early stop waits for a tile's lanes only. The results were bit-equal to the whole batch
    in every run (tests: statuses equal, the rest to 1e-12, with a batch of 21 in tiles of 8, a
    controller batched per lane, the early stop, a saved trajectory, and a map sharded over 2 devices).
    The tile by measurement (libm's log then, ad-hoc, CPU ns at N = 1024, load 1.8): 64 / 128 / 256 /
    512 lanes 54.6 / 53.1 / 56.5 / 70.2 against 70.8 whole; at N = 4096 (load 4.4) 78.6 / 79.0 / 83.7
    against 98.5. The tuner's value programs vmap batches of their 19 cases: under one tile, unchanged.
  - *The log.* The optimized LLVM IR of the fused step (`XLA_FLAGS=--xla_dump_to=...`) still held
    `llvm.log.v8f64`, which the backend splits into calls of libm's `log`, one per lane: four per
    trajectory-step (the power-rate term `exp(gamma log|sigma|)` of each stage); the object file's only
    other external call is `sin` of the disturbance table (once per chunk, not per lane). Written as
    musl's algorithm in array operations (`furuta_jax._internal.linalg.log`, at most 1 ulp from libm
    on 4e5 values over the whole range, tested), there is no call left: 68.3 -> 56.1 ns whole, 50.7 ->
    39.1 ns tiled (the table; at a load of 4-5: 64.3 -> 53.1 and 49.3 -> 37.4). The table's N = 128 row
    runs one program twice (one tile): 50.7 against 40.9 ns is this machine's run-to-run noise. The results move by the log's rounding: N = 1024 metrics within 1.5e-15 (200 steps);
    the default 128 x 128 map labels and event times equal, ITSE within 2.2e-14, final states within
    2.6e-12 relative (1.8e-12 absolute); 256 x 256 (fused and tiled) labels equal, ITSE within 2.2e-12
    relative at one point of 65,536 and within 1e-13 at all but 5 (the test: a 0.4 s batch within
    1e-12 of `jnp.log`'s). The step-size rule's Jacobian runs in NumPy (`_internal.host_eval`, now with
    bitcasts and shifts): without them it was compiled again, and the default map took ~1.5 s longer.
  End to end from an empty cache (fresh processes, load 3-5, one run each, *before*: the same code
  with both changes switched off): `furuta-jax map --grid 256` (fused) 18.9 s -> 12.8 s (tiles off,
  the log on: 12.2 s, the same arrays bit for bit); the default 128 x 128 map (not fused: the log
  only) 5.4 / 7.7 s -> 5.1 / 7.3 s, alternating. `python -m benchmarks.step_variants`, two runs on the
  loaded machine before the idle one the step table above holds (load 2.0-2.4): the fused step at N = 1024 **42.0 ns of CPU and of wall
  from Python, 41.9 ns from the command, the C SIMD program 45.8 ns wall in the same run: 0.92x** (the
  C program ran at 29.7 ns in the session before: against that, 1.41x); N = 64 / 256 39.9 / 47.8 ns;
  metrics within 2.9e-15 of *before*, statuses equal. The first run, at a load of 3.4-4.9: 46.5 / 56.3
  ns of CPU (85.5 / 115 ns wall) against C's 63.2 ns. *Fusion for the process* (`FURUTA_JAX_FUSION=1`)
  stays slower than per program (101 ns at N = 1024), as in the sessions before; not looked into.
  Tried without gain: the Lawson stages' identity propagators skipped in
  the straight form (16 products and 8 sums fewer a step, 2 kernels more; 38.6 against 38.7 ns,
  bit-equal), not kept. Not done: the loop form (small and differentiated batches) in tiles too
  (ad-hoc at N = 1024: 111 -> 96 ns), left whole for the gradients' schedule and memory.
- **A million initial states (met).** `furuta-jax map --grid 1024` ran on this machine in two halves:
  stopped with SIGINT once half its batches were saved, then finished with `--resume` (the saved
  batches were reused, not recomputed): 21 min of wall time at a load of 20-26 on 2 cores, 158 s
  of CPU (about 80 s on the 2 cores of an idle machine). The CPU cost per point falls to a flat
  ~150-160 us from 512^2 on (at 32^2 and 128^2 the process's start-up dominates; the persistent
  compilation cache was warm after the first map). Memory: 326 MB for the first half (the batch's
  working set), 526 MB for the resumed half, which also holds the whole map's arrays for `map.npz`
  and draws the figure. The C brute force (RK4 at 5e-5 s) labels the 1/64 sub-grid exactly as the
  map does.
- **Several processes** are tested: `tests/test_multiprocess.py` starts two `jax.distributed` CPU
  processes on localhost (gloo, the default CPU collectives of jax 0.10.2, set by the launcher
  anyway) through `python -m furuta_jax.cli.distributed`: their map equals one process's, and a
  tuning step with its cases split over the processes (`tuning.objective.shard_cases`) gives one
  process's loss and gradient to rounding. [Several processes and GPUs](docs/guide/cluster.md).
- **The device script** `python -m benchmarks.gpu` is ready (its plumbing is tested on CPU at tiny
  sizes, `tests/test_device_script.py`); no accelerator was lent to this work, so its GPU rows are
  not here yet: a run writes `benchmarks/results_device_<platform>.json` and this page shows its
  rows next to the CPU's."""

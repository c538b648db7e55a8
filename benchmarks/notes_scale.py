"""The prose of BENCHMARKS.md's scale section (``benchmarks.report_scale``)."""

SCALE = """\
What changed, what was tried, and how it was measured (the tables below are rendered from
`benchmarks/results_scale.json`; the machine had 2 cores shared with several other jobs, load
averages of 20 to 30 during these runs, so wall times are inflated several times over and every
figure is an upper bound; CPU seconds of the process are given next to them where the load
distorts the wall time most):

- **Gradients: the checkpoint schedule is built in.** Before, reverse mode through the time loop
  stored every step's intermediates unless the caller asked for `checkpoint=True` (then every
  step was also re-run): 2.2 GB of XLA buffers and 2.9 GB peak memory for 64 x 20 s. Now the
  loop always runs as a scan over chunks whose body is a `jax.checkpoint` (a no-op for the
  forward pass): the gradient keeps one carry per chunk and re-runs a chunk, storing its steps'
  intermediates, when its backward pass comes. The chunk is `SimConfig.block_steps()`: `chunk` if
  given, else a divisor of the steps near 0.35 sqrt(steps) (50 steps at 20 s, dt 1e-3 s). The
  measured CPU-time ratios (tables below) put the default at 7.9x the forward pass as a user calls
  it (11.1x before in the same run; 16.1x wall on an idle machine in the earlier measurement) and
  6.6x with the command's loop option, with peak memory under 1 GB: **the 4x target is not met**,
  the memory target is. The re-run chunk costs one forward pass; the rest is the backward pass of
  the step itself, about 6x the step (many small element-wise adjoint kernels), which a schedule
  cannot shorten (a hand-written adjoint of the step would be the next thing to try; the four
  stages written out instead of a loop made the gradient slower, 6.8x against 5.8x the forward pass
  in CPU time at 64 x 2 s, ad-hoc). Chunks of
  25 / 50 / 100 / 150 steps were tried (ad-hoc wall times at load ~20: 5.3x / 4.0x / 9.2x at
  20 s; CPU times in the table): the intermediates of a chunk (64 lanes x ~2.7 kB per step) should
  stay in the cache, so the factor is a little under the memory-optimal 0.37. `checkpoint=True`
  (each step re-run too, the tuner's setting) costs the same CPU time with the command's loop
  option (6.6x), more without it (9.2x), and the least memory; the tuner keeps it. The gradients
  equal forward mode's and the other schedules' to rounding (`tests/test_gradient_schedule.py`).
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

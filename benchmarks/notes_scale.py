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
- **The step (not improved in this round): 143 ns of CPU per trajectory-step at N = 1024, target 85.**
  The step already uses vectorisable sin/cos and exp/log for the power rate
  (`furuta_jax._internal.linalg.sincos`, `controllers.base.safe_power`). Tried: the four stages
  written out instead of a four-iteration loop (`benchmarks/step_variants.py`, side by side in one
  process): 1.2x slower (table below), as found earlier for single trajectories; accumulating the
  stages without the first stage's select (bitwise the same results): no gain (267 against 239 CPU
  ns in one ad-hoc run, at a lower load than the table's; CPU times on this machine vary by 1.5x
  between runs). The C program's
  Lawson step ran right after on this machine (AMD EPYC, not the Xeon of the latency section, whose
  AVX-512 lanes gave 42.1 ns). Not tried for lack of time on the shared machine: the state as one
  (N, 12) array, the observer's 2 x 2 propagators as plain arithmetic in one fused kernel, a Pallas
  kernel, float32 storage. The small-batch fixed cost (a batch of 8 at 3.2x one trajectory) was not
  worked on.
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

"""The prose of BENCHMARKS.md's scale section (``benchmarks.report_scale``)."""

SCALE = """\
What changed, what was tried, and how it was measured (the tables below are rendered from
`benchmarks/results_scale.json`; the machine had 2 cores shared with several other jobs, load
averages of 20 to 30 during these runs, so wall times are inflated several times over and every
figure is an upper bound; CPU seconds of the process are given next to them where the load
distorts the wall time most):

- **Gradients: the checkpoint schedule is built in.** Before, reverse mode through the time loop
  stored every step's intermediates unless the caller asked for `checkpoint=True` (then every
  step was also re-run); `jax.value_and_grad` through `rollout_batch` as a user calls it took
  16.1x the forward pass. Now the loop always runs as a scan over chunks whose body is a
  `jax.checkpoint` (a no-op for the forward pass): the gradient keeps one carry per chunk and
  re-runs a chunk, storing its steps' intermediates, when its backward pass comes. The chunk is
  `SimConfig.block_steps()`: `chunk` if given, else a divisor of the steps near 0.35 sqrt(steps)
  (50 steps at 20 s, dt 1e-3 s). Measured on 64 x 20 s without XLA flags (ad-hoc, in the same
  process, wall times at load ~20, so only indicative): chunks of 25 / 50 / 100 steps gave 5.3x /
  4.0x / 9.2x the forward pass, and 50 / 200 / 1000 steps at 2 s gave 6.9x / 8.0x / 8.5x: the
  chunk's intermediates (64 lanes x ~2.7 kB per step) should stay in the cache, so the factor is
  under the memory-optimal 0.37. `checkpoint=True` (each step re-run too) is kept as the
  least-memory mode. The gradients equal forward mode's and the other schedules' to rounding
  (`tests/test_gradient_schedule.py`).
- **The step (not improved in this round).** The step already uses vectorisable sin/cos and
  exp/log for the power rate (`furuta_jax._internal.linalg.sincos`, `controllers.base.safe_power`).
  Tried: the four stages written out instead of a four-iteration loop (`benchmarks/step_variants.py`,
  side by side in one process): slower (table below), as found earlier for single trajectories.
  Not tried for lack of time on the shared machine: the state as one (N, 12) array, the observer's
  2 x 2 propagators as plain arithmetic in one fused kernel, a Pallas kernel, float32 storage. The
  small-batch fixed cost (a batch of 8 at 3.2x one trajectory) is unchanged.
- **A million initial states.** `furuta-jax map --grid 1024` ran on this machine in two halves: stopped
  with SIGINT once half its batches were saved, then finished with `--resume` (the saved batches
  were reused, not recomputed). Memory is bounded by the batch and the map's own arrays (the
  resumed half holds the whole map for `map.npz` and the figure). The C brute force (RK4 at
  5e-5 s) labels the 1/64 sub-grid.
- **Several processes** are tested: `tests/test_multiprocess.py` starts two `jax.distributed` CPU
  processes on localhost (gloo, the default CPU collectives of jax 0.10.2, set by the launcher
  anyway) through `python -m furuta_jax.cli.distributed`: their map equals one process's, and a
  tuning step with its cases split over the processes (`tuning.objective.shard_cases`) gives one
  process's loss and gradient to rounding. [Several processes and GPUs](docs/guide/cluster.md).
- **The device script** `python -m benchmarks.gpu` is ready (its plumbing is tested on CPU at tiny
  sizes, `tests/test_device_script.py`); no accelerator was lent to this work, so its GPU rows are
  not here yet: a run writes `benchmarks/results_device_<platform>.json` and this page shows its
  rows next to the CPU's."""

"""The prose of BENCHMARKS.md's scale section (``benchmarks.report_scale``)."""

SCALE = """\
What changed, what was tried, and how it was measured (the tables below are rendered from
`benchmarks/results_scale.json`; the machine had 2 cores shared with several other jobs, load
averages of 20 to 30 during these runs, so wall times are inflated several times over and every
figure is an upper bound; CPU seconds of the process are given next to them where the load
distorts the wall time most):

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

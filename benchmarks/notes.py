"""The prose of BENCHMARKS.md (the numbers come from results.json)."""

INTRO = """\
Produced by `python -m benchmarks.run` (issue 5) on {cpu}, {cores} cores, JAX {jax}, started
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
How the targets are measured: (1) the fast setting against the fine reference, Table 1 (16
metrics) and map labels on a 16 x 16 sub-grid (every 8th point of each axis) of the default map;
(2) trajectory-seconds simulated per second on the default map workload, furuta-jax at its fast
setting over all devices against numba at the reference step over all cores (the same map,
numba on a 32 x 32 sub-grid, every 4th point, run alternately with furuta-jax in one process);
(3) wall time of the whole map in a fresh process including compilation against the numba
estimate (median, its compile time not counted), labels compared on the 32 x 32 sub-grid; (4) 64 rollouts of 20 s through
`rollout` under `jax.value_and_grad`; (5) trace + XLA compile of `simulate` and `simulate_batch`
in a fresh process."""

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
`simulate_batch` of the simulator as it was before this work (`furuta_jax/sim/simulation.py` of
commit 7090c07: flat state vector, libm `pow`, straight-line RK4 stages) against the current one,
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
## What changed in the hot loop, what was tried, what is left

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

Where the factors of targets 2 and 3 come from: at the same step (plain RK4, dt = 5e-5, float64,
both cores) furuta-jax and numba are about on par per trajectory-step (see the RK4 rows of the
throughput table: 1.0x at N = 8192, 0.85x at N = 1024, in this run). The 10-20x of the targets is
the step-size lever (20x fewer steps at dt = 1e-3, each about 1.2x the cost of an RK4 step),
which keeps Table 1 within 1e-5 and every map label of the fine reference. On the same machine
earlier in the session, under heavier load from other jobs, numba ran about 2.5x slower per step
than in this run while furuta-jax changed less, so the ratios move with the load; they are
measured in alternation (map) or back to back (throughput) for that reason.

Left, and why:

- **Single trajectories are slower than before** (see the before/after table, N = 1): the
  unstacked state and the stage loop run about 180 small XLA kernels per step, and at N = 1 each
  costs a fixed 100-150 ns of XLA:CPU runtime; the old flat state needed about 60. From N of a few
  dozen on, the new step is faster, and batches are the intended use (`simulate_batch`, maps,
  tuning); a flat single-trajectory path was not added, to keep one implementation.
- **Distance to the machine's limit.** The best batched step (RK4, float64, both cores, about
  140 ns per trajectory-step) is about 10x the hand-vectorised C loop of the issue (13 ns): each
  stage still materialises some 30 arrays through memory, where a C loop keeps the state in
  registers; XLA:CPU cannot fuse a whole step into one kernel.
- **Gradients (target 4, missed by about 1.6x).** `value_and_grad` costs about 6x the forward
  pass, not 4x (4x-4.4x for a single rollout); memory is bounded (under 1 GB for 64 rollouts of
  20 s, against 2 GB allowed). Chunk checkpointing re-runs the forward once, and
  the reverse pass of a step runs about 3x as many XLA kernels as its forward (transposed
  operations, the stage loop's residual stacks); at 64 rollouts the per-kernel runtime dominates
  (a profile put about 40 % of the backward in XLA:CPU's thunk executor and 10 % in page faults of
  per-call buffers). Tried: checkpointing each step instead of each chunk (about 10x), chunks of
  200 steps (slower, less memory), an unrolled stage loop (about 14x), forward mode over the 7
  gains with `jacfwd` (about 14x)."""

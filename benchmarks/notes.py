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
setting over all devices against numba at the reference step over all cores (both with the same
map, numba on a 32 x 32 sub-grid, every 4th point, scaled to the full grid); (3) wall time of the
whole map in a fresh process including compilation against the numba estimate (its compile time
not counted), labels compared on the 32 x 32 sub-grid; (4) 64 rollouts of 20 s through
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
(*compile*), then one run of it until the labels are on the host (*run*); imports not counted.
Each device runs its half of the grid in vmapped blocks of 1024 (`lax.map`). The numba rows run
a sub-grid of the same map (every 4th / 8th point, early exit at an event) and are scaled to the
full grid; numba's compile time is not counted in its favour."""

BASELINE = """\
`simulate_batch` of the simulator as it was before this work (`furuta_jax/simulation.py` of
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

CLOSING = ""

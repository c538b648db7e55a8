"""Prose of BENCHMARKS.md's start-up section: the cold start of a 32 x 32 map, the changes after the
fast step became the default route and what each gave (numbers from ad-hoc same-round runs)."""

COLD_START = """\
**A cold map's critical path** (the changes since the idle table above; each measured as a fresh
`furuta-jax map --grid 32` with an empty cache on the shared 2-core machine while another job kept
both cores busy, so wall times are upper bounds; every commit's `map.npz` is bit for bit main's):

| change | XLA programs compiled | CPU (s), min | wall (s), min |
|---|---|---|---|
| before (main, `ml_dtypes` 0.7.0) | 2 | 4.65 | 4.86 |
| `ml_dtypes` 0.7.0 excluded | 2 | 5.44 | 5.47 |
| the map's program lowered before the rule traces | 2 | 4.63 | 4.74 |
| the rule's Jacobian run with NumPy | 1 | 3.56 | 3.68 |
| the command leaves without the interpreter's teardown | 1 | 3.38 | 3.51 |

(4 rounds, load average 2.7-4.4: the rows differ by less than the noise between rounds of the
same commit, 3.4-6.9 s of CPU; the single measurements below are the steadier figures.)

- **All of them against the C brute force, same rounds, loaded** (5 rounds, load average 6.1-7.1
  while three test suites ran on the 2 cores; `main` with `ml_dtypes` 0.7.0): the cold map took
  12.6 s (median; minimum 8.1 s, 6.7 s of CPU) before and 9.6 s (7.2 s, 4.8 s of CPU) now, the C
  SIMD RK4 program (2 threads) 10.7 s (8.0 s) on the same points.
- **On the idle machine, all of them** (the table above: `python -m benchmarks.startup --reps 5`,
  load 1.4-2.0, the benchmark's own processes): the cold map 3.16 s (median 3.56 s) against 2.78 s
  (median 3.07 s) for the C SIMD brute force in the same rounds, **1.14x: not met**; before
  (`12ba8d3`, in the same rounds and the same environment, so with `ml_dtypes` 0.6.0 too) 3.80 s.
  Warm 2.07 s (met: 0.74x). A run of 3 rounds minutes earlier (load 0.5-1.6) gave 3.12 s against
  3.37 s for the C program (0.93x; before 4.18 s): the C program's own time moved by 20 % between
  the two runs, so the ratio sits at the line within this machine's noise.
- **Multi-output fusion with the loop stages** (tried after the merge, a one-off patch of the
  map's evaluator; 3 + 2 alternating rounds, load 1.3-2.0): a cold 32 x 32 map 2.67-3.38 s against
  3.29-3.73 s, but the default 128 x 128 map 5.85-5.94 s against 4.87-5.11 s (the fused loop runs
  slower a step), and the results move in the last bits (the ITSE by about 1e-13); not kept.
- **`ml_dtypes` 0.7.0 excluded** (`pyproject.toml`: `ml_dtypes>=0.5,!=0.7.0`). JAX's dtype
  package registers its NumPy ufunc loops at import; version 0.7.0 does it through
  `PyUFunc_AddLoop`'s linear search (quadratic in the loops registered): 0.51-0.89 s of CPU, where
  0.6.0 takes 4 ms with the same dtypes (JAX asks for >= 0.5). `import furuta_jax.cli.main`: 1.45 s
  of CPU against 0.90 s (6 rounds each, minimum, load 3). A reinstall (`pip install -e .`) picks 0.6.0.
- **The map's program lowered first** (`furuta_jax.maps.speculate.compile_ahead` returns once the
  background thread has lowered it). Tracing holds Python's lock; the map's tracing (0.18-0.19 s
  alone) took 0.33-0.45 s while the step-size rule traced its Jacobian on the main thread at the
  same time. Now the rule, the input checks and the figure warm-up run while XLA compiles the map.
- **The rule's Jacobian with NumPy** (`furuta_jax._internal.host_eval`, used by
  `closed_loop_jacobian` for concrete inputs outside a trace). The 8 x 8 Jacobian's program
  compiled in 0.32-0.49 s on the second core, beside the map's compilation; its traced program
  (about 650 equations of elementwise, shape and call primitives) now runs equation by equation on
  NumPy arrays in about 10 ms, to 1e-12 of the compiled values for every controller and rig part
  (`tests/test_host_eval.py`; for the paper's NDO-SMC bit for bit); an uncovered primitive compiles
  the program as before. One XLA program is compiled per cold map instead of two.
- **No teardown** (`furuta_jax._internal.startup.end_command`). After its files are written and
  its streams flushed, the command leaves with `os._exit`: Python's teardown of JAX's caches,
  XLA's client and thread pools took 0.28-0.41 s, now 0.03 s (4 runs each, load 4.7). Not in a
  `jax.distributed` run (it shuts down at exit) or when a stream cannot be flushed.
- **Bytecode** (`benchmarks.tasks_startup`). The benchmark machine sets `PYTHONDONTWRITEBYTECODE`,
  so every module of the package was compiled from source in every timed process (about 0.11 s
  for the imports and the parser alone, 6 rounds, load 2.6); the task now writes the package's
  bytecode before timing, as `pip install` does for a user (the C program is compiled ahead too).
- **Where a cold map spends its time now** (one quiet moment, load 2.4, seconds into the
  process): imports done at 0.50, the map's program traced (0.18) and lowered (0.07) by 0.83,
  compiled by XLA by 2.08 (1.25 s), simulated, written and drawn by 2.29.
- **Tried and dropped.** The map's XLA compilation is the one large item left. Its optimised
  program has 6565 HLO lines in 127 fused kernels, most of them recomputing the same elementwise
  producers (four copies of a 237-instruction kernel, and so on); XLA's own passes take about 0.5
  s of it (Shardy 0.13 s), LLVM the rest. A smaller program has other kernel boundaries, and
  XLA:CPU always lets LLVM fuse a multiply and an add, so the rounding moves: multi-output fusion
  for the map compiled in 1.13 s against 1.55 s but moved ITSE by 1.1e-13 and the final states
  by 8.7e-13; `xla_backend_optimization_level=2` compiled faster (1.50 s against 1.84 s) with other
  bits; level 1, `xla_llvm_disable_expensive_passes` and GSPMD instead of Shardy kept the bits but
  not the time (within the noise). Ahead-of-time export (`jax.export` of the map's program, the
  pytrees flattened): bit-identical, 52 KB, but tracing and lowering the exported call took
  0.24-0.31 s against 0.40-0.45 s for the traced program (load 3): about 0.15 s, for a new runtime
  dependency (`flatbuffers`) and an artifact to regenerate whenever the simulation's code changes;
  not done. The tune parser's import of the tuning package costs 0.026 s with bytecode: left.
"""

QUICK_FORM = """\
**Where a cold 32 x 32 map's time goes, and the small map's quick form** (this series; the shared
2-core machine at load 3-5 throughout, so wall times are upper bounds and the comparisons are side by
side in the same process or in alternating rounds).

- **Profile** (one cold `furuta-jax map --grid 32` with every phase marked, load 4, seconds from
  the start of its first statement): `import furuta_jax` (JAX with it) done at 0.57-0.68 s, the parser and
  the spec by 0.60-0.72 s; the map's program traced and lowered in the background thread by
  1.03-1.16 s (0.42 s; the main thread waits); XLA compiles it for 2.3-2.9 s of wall (1.0-1.5 s of
  CPU: the rest is the other jobs' share of the cores); meanwhile the step-size rule traces its
  Jacobian (0.30 s) and the figure warm-up draws its stand-in (1.5 s, load 4); then the simulation
  0.14-0.18 s, `map.npz` 0.005 s, the figure 0.17-0.25 s, and the exit. A CPU profile of the
  compilation (`perf`): LLVM 36 % of the process's samples (its optimisation passes 20 %, machine
  code 16 %), XLA's HLO passes 14 % (Shardy 6 %), the MLIR fusion emitters 10 %. Tracing: about 1500
  equations, 770 of them calls through `jax.numpy`'s jitted ufuncs (the step's code; left).
- **The quick form** (`furuta_jax.maps.compute.program_form`; at most
  `QUICK_COMPILE_MAX_WORK` = 2e6 trajectory-steps, all chunks together): the loop stages, one time
  loop over the horizon instead of the early stop's ten chunks, multi-output fusion, and XLA:CPU's
  classic kernel emitter (`xla_cpu_use_fusion_emitters=false`, set for that program only). The
  32 x 32 map's program compiled in 1.00 s of CPU (minimum of 9, median 1.50 s) against 1.52 s (2.02 s)
  for the loop form, alternating in one process (load 3.5-4.7); fused with the MLIR emitters 1.08 s
  (1.83 s), the emitters off alone 1.31 s (2.01 s, bit for bit the loop form's results), one loop
  alone no faster; through `program_form` itself (its quick form against the loop form it gives
  with the bound at 0, 7 alternating compilations, load 2.0-2.3) 1.12 s against 1.61 s (medians 1.31 s
  and 1.92 s; wall equal to CPU: XLA compiles this program on one thread). The run (all chunks of
  the map, two devices, minimum of 7): 0.29 s against
  0.24 s; with the MLIR emitters the fused loop ran 0.57 s against 0.26 s (it is these kernels with
  several outputs that the classic emitter compiles faster and runs twice as fast). At 64 x 64 the
  quick form ran 1.27 s against 0.83 s, about its compile saving: hence the bound at 2e6 (the default
  128 x 128 map keeps the loop form, 256 x 256 and larger the straight fused one). The results move by
  rounding: statuses equal at every point, ITSE within 2.1e-14 relative, final states 1.7e-14,
  event times 1.9e-16 (`tests/test_map_forms.py` checks 1e-12 on a map with diverging points).
  Newer XLAs removed the emitter option and refuse a program that names it, so a thread started
  with the compile-ahead compiles a one-operation program with it first (about 0.05-0.09 s of CPU
  under load, while the spec is checked; without the option the quick form keeps XLA's emitters).
- **End to end, before and after** (a cold `furuta-jax map --grid 32`, this code and main `9af54d4`
  alternating, 8 rounds each time): with every change of this series (load 4.2-4.7) 3.16 s (median
  4.34 s; CPU 2.85 s, median 4.08 s) against 3.65 s (5.61 s; 3.53 s, 5.35 s); with the quick form
  alone (load 3.2-3.7) 2.45 s (3.72 s; 3.29 s, 3.84 s) against 2.49 s (4.92 s; 3.39 s, 5.35 s). Loaded
  runs of the benchmark (load 3.2-5.2, 4 rounds): cold 3.39 s against 3.38 s before, medians 3.75 s
  against 4.22 s, the C SIMD program 4.65 s; at load 4.4-8: 3.65 s against 4.46 s before and 5.09 s
  for C SIMD. **The table above, measured again on the idle machine** (load 1.1-1.7, 3 rounds, with
  the merged step changes too): cold 1.49 s (median 2.02 s) against 1.67 s (2.54 s) before and 1.90 s
  for the C SIMD brute force, **0.78x: met**; warm 1.06 s against 1.09 s. This machine ran every
  figure faster that hour than in the idle run of the day before (the C program 1.90 s against 2.78
  s), so compare within one table only.
- **Remote paths** (`furuta_jax._internal.startup.skip_remote_paths`): JAX imports `etils.epath`
  where it is installed (flax and orbax bring it; the test extra does), about 75 modules; the
  command, whose cache is a local folder, marks it absent before JAX is imported, and JAX uses
  `pathlib`. `import furuta_jax.cli`: 0.97 s of CPU against 1.06 s (minimum of 10 alternating
  rounds, load 3-4).
- **Tried and dropped** (the same in-process comparison of the loop form's compilation, 3-4 rounds
  each, load 4-5): `xla_backend_optimization_level` 1 or 2, `xla_llvm_disable_expensive_passes`,
  `xla_cpu_prefer_vector_width=256`, `xla_cpu_max_isa=AVX2`,
  `xla_cpu_enable_concurrency_optimized_scheduler=false`: none faster beyond the noise. The straight
  stages fused compile slowest (1.74 s, median 1.97 s). The parser's imports of the tuning and export
  packages (0.01-0.04 s each, for `tune`'s and `export`'s option choices) are left: both packages
  import all their modules in their `__init__`.
- **Left.** Importing JAX (about 0.6-0.9 s of CPU), the map's tracing (0.2-0.4 s, the step's
  `jax.numpy` calls) and its compilation (1.0 s of CPU in the quick form) are most of a cold map;
  while XLA compiles, the rule and the figure warm-up (about 1 s of Python together) hold the other
  core, so a shorter compilation alone stops paying once it is shorter than they are.
"""

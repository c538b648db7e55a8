"""The start-up part of BENCHMARKS.md's latency section, from ``benchmarks.tasks_startup``'s results:
the map-end-to-end row of the targets table, the end-to-end table and the C step costs."""

from __future__ import annotations

from furuta_jax.output.markdown import table

from benchmarks.fmt import mmm as _mmm
from benchmarks.fmt import num as _f
from benchmarks.notes_startup import COLD_START, QUICK_FORM


TRIED = """\
What a fresh map does to start, what was tried, what each gave. Each change was measured as a fresh
`furuta-jax map --grid 32` with an empty cache, every commit of the series in the same rounds
(2 rounds, minimum; load average 10-11 on the 2 cores, so the wall times are upper bounds and the
CPU seconds, user + system of the process, are the steadier figure):

| change | XLA programs compiled | CPU (s) | wall (s) |
|---|---|---|---|
| before | 69 | 8.79 | 26.2 |
| the step checks evaluate eagerly only under a trace | 3 | 6.04 | 17.9 |
| matplotlib's first figure paid in a thread while XLA compiles | 3 | 6.30 | 17.0 |
| the garbage collector off during the imports, then frozen | 3 | 6.17 | 16.3 |
| the observer matrix of host gains in NumPy | 2 | 5.95 | 14.7 |
| the map's step compiled ahead of the step-size rule | 2 | 5.74 | 14.8 |
| all of them (this code) | 2 | 5.45 | 14.0 |

- **Eager only under a trace.** The step checks wrapped the step-size rule in
  `jax.ensure_compile_time_eval()` for the case of concrete inputs inside a user's `jit`; outside a
  trace it made every constant operation of the Jacobian's trace run op by op, each a small compiled
  program (64 of them), and the Jacobian compiled twice (the rule's call and the check's call sat in
  different evaluation contexts). The context is now entered only while a trace is active.
- **Figure warm-up** (`furuta_jax.output.warmup`). The first figure of a process cost 0.95 s of CPU,
  a second one 0.28 s (imports, font list, fonts, mathtext parser). A thread draws a stand-in figure
  once XLA starts compiling (Python's lock is released then); the real figure waits for it and is byte
  for byte the same. The map's `plot_map` went from 0.56 to 0.20 s of CPU on the main thread; the
  process's CPU total does not drop, its critical path does.
- **Garbage collector** (`furuta_jax._internal.startup`). Full collections walked the objects of the
  imports again and again: 1.1-1.3 s of collector time in a cold map (load 7), 0.3 s with the collector
  off during the imports and `gc.freeze()` after them, with a first generation of 10,000.
- **Observer matrix in NumPy** for NumPy gains (the step-size rule on the host): one compiled program
  fewer; the same numbers (its entries are the gains, -1 and 0).
- **Compiled ahead** (`furuta_jax.maps.speculate`). The rule gives 1e-2 s whenever its stability
  limit does not bind (the paper's plant and gains), so the map's step compiles for that step in a
  background thread while the Jacobian compiles and the inputs are checked; the run reuses the
  program only for the same map (fingerprint, `dt` included), a wrong guess compiles again. Not
  started when `--out` or the simulation count will be refused, so an error line does not wait.
- **Tried and dropped.** XLA:CPU at `xla_backend_optimization_level=0` changes the map's results
  (another hash of labels and metrics) and did not shorten the step's compilation; for the Jacobian
  alone it is bit-identical but saves 0.08 s of 0.33 s. `xla_llvm_disable_expensive_passes`,
  `xla_cpu_parallel_codegen_split_count` 1 or 2, `xla_cpu_use_fusion_emitters=false`,
  `xla_cpu_enable_fast_min_max=false`, `xla_cpu_copy_insertion_use_region_analysis=false`: same
  results, the step's compilation 1.5-2.1 s of CPU against 1.7 s (noise on the loaded machine).
  Without the small-loop option the compilation is no shorter (2.0 s) and the metrics differ in the
  last bits. Ahead-of-time export would save only the step's tracing and lowering (about 0.35 s of
  CPU); XLA still compiles it in a fresh process, so it was not done.
- **Left.** Importing JAX costs about 1 s of CPU, 0.4-0.5 s of it in `ml_dtypes`' extension module
  (NumPy's ufunc-loop registration, `PyUFunc_AddLoop`, quadratic in the loops registered); the map
  step's XLA compilation, 1.5-1.8 s of CPU on one thread, is the program of the step itself; the tune
  command's option choices import the tuning package (about 0.05 s) when any command builds its parser.
- **On the idle machine, after the fast step became the default route** (that run of the start-up benchmark, load
  0.9-1.5): the cold map takes 3.47 s against 2.33 s for the C SIMD brute force in the same rounds
  (**1.49x: not met**), warm 2.30 s (**met**: 0.99x); the C program ran faster than in the run
  before (2.33 s against 2.99 s), so the machine was quicker overall; imports and set-up 1.24 s of
  the warm run.
- **On the idle machine, the run before** (load 0.7-1.8, after merging the step's XLA options): the
  cold map takes 4.97 s against 9.82 s before and 2.99 s for the C SIMD brute force (1.66x; the C
  program too runs faster idle, 2.99 s against 4.02 s in the earlier idle measurement), warm 3.46 s
  against 3.96 s (1.16x). Importing JAX alone takes 1.83 s of it. **The target is not met**, cold
  or warm; against the scalar C brute force (17 s) the cold map is 3.4x faster.
"""
"""Prose of the start-up section: the changes measured one by one (numbers from ad-hoc same-round runs)."""


def _c_map(s, solver, layout):
    for r in s["c_map"].values():
        if r["solver"] == solver and r["layout"] == layout:
            return r
    return None


def _c_step(s, solver, layout, threads, n):
    for r in s["step_costs"]:
        if (r["solver"], r["layout"], r["threads"], r["n"]) == (solver, layout, threads, n):
            return r["ns_per_traj_step"]["min"]
    return None


def _label(s, key):
    v = s["labels"].get(f"{key}_vs_furuta_jax_map")
    return f"{100 * v['equal_fraction']:.2f} % of {v['points']}" if v else "-"


def target_row(s) -> list[str]:
    """The targets table's row of the small map end to end against the C brute force (RK4 at 5e-5 s)."""
    cold, warm = s["cli_s"]["cli_cold"]["min"], s["cli_s"]["cli_warm"]["min"]
    scalar, simd = (_c_map(s, "rk4", lay) for lay in ("scalar", "simd"))
    c = min(r["process_s"]["min"] for r in (scalar, simd) if r)
    met = lambda t: "yes" if t <= c else f"**no** ({t / c:.2f}x)"  # noqa: E731
    b = s["cli_s"].get("before_cold")
    return [f"{s['grid']} x {s['grid']} map end to end (fresh process) no slower than the C brute force "
            f"(RK4, dt 5e-5 s, {s['threads']} threads)",
            f"{_f(b['min'])} s empty cache ({b['min'] / c:.2f}x), same run" if b and c else "-",
            f"{_f(cold)} s empty cache, {_f(warm)} s warm cache; C {_f(scalar and scalar['process_s']['min'])} s scalar, "
            f"{_f(simd and simd['process_s']['min'])} s SIMD", f"empty cache {met(cold)}, warm {met(warm)}"]


def step_summary(s) -> str:
    """The C Lawson RK4 step (1 thread) at N = 1 / N = 1024, scalar and SIMD, for the per-step row."""
    def pair(layout):
        return " / ".join(_f(_c_step(s, "lawson_rk4", layout, 1, n)) for n in (1, 1024))
    return f"; C scalar {pair('scalar')}, C SIMD {pair('simd')}"


def render(s, numba) -> list[str]:
    """Markdown lines of the start-up tables; ``numba(solver, n, threads)``: numba's ns per
    trajectory-step from the ``references`` task of the same run (or ``None``)."""
    m, cli, imp = s["map"], s["cli_s"], s["imports_s"]
    warm_vs_cold = s["labels"].get("cli_warm_vs_furuta_jax_map")
    rows = [
        [f"`furuta-jax map --grid {s['grid']}`, empty compilation cache", _f(cli["cli_cold"]["min"]), _mmm(cli["cli_cold"]), "-",
         "(the map)"],
        ["the same, warm cache (second run)", _f(cli["cli_warm"]["min"]), _mmm(cli["cli_warm"]), "-",
         f"{100 * warm_vs_cold['equal_fraction']:.2f} % of {warm_vs_cold['points']}" if warm_vs_cold else "-"],
    ]
    commit = (s.get("before_commit") or "")[:7]
    for key, text in (("before_cold", "empty compilation cache"), ("before_warm", "warm cache")):
        if key in cli:
            lab = s["labels"].get(f"{key}_vs_furuta_jax_map")
            rows.append([f"before (`{commit}`), {text}", _f(cli[key]["min"]), _mmm(cli[key]), "-",
                         f"{100 * lab['equal_fraction']:.2f} % of {lab['points']}" if lab else "-"])
    for solver, name in (("rk4", "RK4"), ("lawson_rk4", "Lawson RK4")):
        for layout in ("scalar", "simd"):
            r = _c_map(s, solver, layout)
            if r:
                rows.append([f"C {layout}, {name}, dt {_f(r['dt'])} s ({r['steps']} steps), {r['threads']} threads",
                             _f(r["process_s"]["min"]), _mmm(r["process_s"]), _f(r["loop_s"]["min"]),
                             _label(s, f"{solver}_{r['dt']:g}_{layout}")])
    for name, t in imp.items():
        rows.append([f"`{name}`", _f(t["min"]), _mmm(t), "-", "-"])
    cold, warm, fj = cli["cli_cold"]["min"], cli["cli_warm"]["min"], imp.get("python -c 'import furuta_jax'", {}).get("min")
    cache = s.get("cache_after_cold", {})
    out = ["", f"### Start-up: a {s['grid']} x {s['grid']} map end to end", "",
           f"`benchmarks.tasks_startup`: the default map's settings on a {s['grid']} x {s['grid']} grid ({m['points']} initial "
           f"states, {m['t_final']:g} s, NDO-SMC, varied plant, disturbances; furuta-jax takes {m['solver']} at dt "
           f"{_f(m['dt'])} s by the step-size rule). Each time is a fresh process from spawn to exit (the CLI: to its files "
           f"written; the C program: input read, labels and metrics written), {s['reps']} rounds of all runs one after the "
           f"other; the C program (`benchmarks/c_ref/furuta_ref.c`, `cc -O3 -march=native -fopenmp`) on the initial states "
           f"read back from the map's `map.npz`, with early stop at the event. *Scalar*: one trajectory per OpenMP "
           f"iteration; *SIMD*: 8 per AVX-512 vector (glibc's vector math)."
           + (" The package's Python bytecode is written before the timed runs, as `pip install` does." if s.get("bytecode_ahead") else ""), "",
           table(["run", "process (s), min", "median (min-max) (s)", "C loop alone (s), min", "labels equal to the furuta-jax map"],
                 rows), "",
           f"From these minima: compilation and cache writing cost the first run {_f(cold - warm)} s (cold less warm); the "
           f"warm run spends {_f(warm - fj if fj is not None else None)} s after what `import furuta_jax` alone takes. "
           f"The cache held {cache.get('files', '-')} file(s) ({_f(cache.get('bytes', 0) / 1e6)} MB) after the first run."]
    agree = s.get("before_map_agreement")
    if "before_map_identical" in s and (s["before_map_identical"] or not agree):
        out[-1] += (f" The before and after maps are {'identical' if s['before_map_identical'] else '**not** identical'} "
                    f"(every array of `map.npz`, bit for bit).")
    elif agree:
        out[-1] += (f" The before and after maps: statuses {'equal' if agree['status_equal'] else '**not** equal'}, "
                    f"the other arrays of `map.npz` equal to {agree['max_rel']:.1e} relative (rounding: the program's "
                    f"form differs).")
    load = s.get("load_1min")
    if load:
        out[-1] += (f" Load average (1 min) at the start of each round: "
                    f"{', '.join(_f(x) for x in load['rounds'])}; at the end {_f(load['end'])}.")
    run = s.get("run")
    if run:
        out[-1] += (f" This table was measured by `python -m benchmarks.startup` ({run['cpu']}, {run['cpu_count']} cores, "
                    f"load average {', '.join(_f(x) for x in run['started_load_average'])} at its start), apart from the "
                    f"rest of this section" + (f"; the C per-step table below is from {s['step_costs_from']}" if s.get("step_costs_from") else "") + ".")
    ph = s.get("warm_phases", {})
    if "run_map" in ph:
        v, r = ph["validate"], ph["run_map"]
        out += ["", f"A warm run phase by phase (`benchmarks.tasks_startup.phases`, one fresh process with the CLI's settings, "
                f"seconds JAX reports through `jax.monitoring`): imports and set-up {_f(ph['imports_s'])} s; `MapSpec.validate` "
                f"(the step-size rule) {_f(v['wall_s'])} s, of which XLA compilation {_f(v['xla_compile_s'])} s and tracing and "
                f"lowering {_f(v['trace_s'] + v['lower_s'])} s; `run_map` {_f(r['wall_s'])} s: tracing {_f(r['trace_s'])} s, "
                f"lowering {_f(r['lower_s'])} s, XLA compilation {_f(r['xla_compile_s'])} s, cache reads {_f(r['cache_read_s'])} s, "
                f"the rest (simulation, files, figure) {_f(r['rest_s'])} s."]
    out += ["", QUICK_FORM, "", TRIED, "", COLD_START]
    srows = []
    for r in s["step_costs"]:
        nb = numba(r["solver"], r["n"], r["threads"]) if r["layout"] == "scalar" else None
        srows.append([r["solver"], _f(r["dt"]), r["layout"], r["threads"], r["n"], r["steps"], _mmm(r["ns_per_traj_step"]), _f(nb)])
    out += ["", "Per-step cost of the C loop: ns per trajectory-step of the loop alone (no early stop, initial states "
            "that stay alive), next to numba's (`benchmarks/numba_ref.py`, same step, from the `references` task of this run, "
            "numba ran RK4 on all threads only). A SIMD block of 8 lanes computes all 8 even for N = 1.", "",
            table(["solver", "dt (s)", "C layout", "threads", "N", "steps", "C ns per traj-step", "numba ns (min)"], srows)]
    return out

"""The start-up part of BENCHMARKS.md's latency section, from ``benchmarks.tasks_startup``'s results:
the map-end-to-end row of the targets table, the end-to-end table and the C step costs."""

from __future__ import annotations

from furuta_jax.output.markdown import table

from benchmarks.fmt import mmm as _mmm
from benchmarks.fmt import num as _f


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
           f"iteration; *SIMD*: 8 per AVX-512 vector (glibc's vector math).", "",
           table(["run", "process (s), min", "median (min-max) (s)", "C loop alone (s), min", "labels equal to the furuta-jax map"],
                 rows), "",
           f"From these minima: compilation and cache writing cost the first run {_f(cold - warm)} s (cold less warm); the "
           f"warm run spends {_f(warm - fj if fj is not None else None)} s after what `import furuta_jax` alone takes. "
           f"The cache held {cache.get('files', '-')} file(s) ({_f(cache.get('bytes', 0) / 1e6)} MB) after the first run."]
    if "before_map_identical" in s:
        out[-1] += (f" The before and after maps are {'identical' if s['before_map_identical'] else '**not** identical'} "
                    f"(every array of `map.npz`, bit for bit).")
    load = s.get("load_1min")
    if load:
        out[-1] += (f" Load average (1 min) at the start of each round: "
                    f"{', '.join(_f(x) for x in load['rounds'])}; at the end {_f(load['end'])}.")
    ph = s.get("warm_phases", {})
    if "run_map" in ph:
        v, r = ph["validate"], ph["run_map"]
        out += ["", f"A warm run phase by phase (`benchmarks.tasks_startup.phases`, one fresh process with the CLI's settings, "
                f"seconds JAX reports through `jax.monitoring`): imports and set-up {_f(ph['imports_s'])} s; `MapSpec.validate` "
                f"(the step-size rule) {_f(v['wall_s'])} s, of which XLA compilation {_f(v['xla_compile_s'])} s and tracing and "
                f"lowering {_f(v['trace_s'] + v['lower_s'])} s; `run_map` {_f(r['wall_s'])} s: tracing {_f(r['trace_s'])} s, "
                f"lowering {_f(r['lower_s'])} s, XLA compilation {_f(r['xla_compile_s'])} s, cache reads {_f(r['cache_read_s'])} s, "
                f"the rest (simulation, files, figure) {_f(r['rest_s'])} s."]
    srows = []
    for r in s["step_costs"]:
        nb = numba(r["solver"], r["n"], r["threads"]) if r["layout"] == "scalar" else None
        srows.append([r["solver"], _f(r["dt"]), r["layout"], r["threads"], r["n"], r["steps"], _mmm(r["ns_per_traj_step"]), _f(nb)])
    out += ["", "Per-step cost of the C loop: ns per trajectory-step of the loop alone (no early stop, initial states "
            "that stay alive), next to numba's (`benchmarks/numba_ref.py`, same step, from the `references` task of this run, "
            "numba ran RK4 on all threads only). A SIMD block of 8 lanes computes all 8 even for N = 1.", "",
            table(["solver", "dt (s)", "C layout", "threads", "N", "steps", "C ns per traj-step", "numba ns (min)"], srows)]
    return out

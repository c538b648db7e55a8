"""The latency section of BENCHMARKS.md, from the results of ``benchmarks.latency``
(``benchmarks/results_latency.json``)."""

from __future__ import annotations

from furuta_jax.output.markdown import table

from benchmarks import notes, report_startup
from benchmarks.fmt import mmm as _mmm
from benchmarks.fmt import num as _f


def _get(results, name, variant=None, label=None):
    for t in results["tasks"]:
        r = t["result"]
        if t["task"] == name and (variant is None or t["variant"] == variant) and "error" not in r:
            if label is None or r.get("label") == label:
                return r
    return None


def _numba(results, solver, n, threads=1):
    ref = _get(results, "references")
    for row in (ref or {}).get("rows", []):
        if row["impl"] == "numba" and row["solver"] == solver and row["n"] == n and row["devices"] == threads:
            return row["ns_per_traj_step"]["min"]
    return None


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def render(results) -> str:
    m = results["meta"]
    sb, sa = _get(results, "single", "before"), _get(results, "single", "after")
    gb, ga = _get(results, "grad", "before"), _get(results, "grad", "after")
    mb, m3, mauto = (_get(results, "map_dt", label=x) for x in ("before", "after_1e-3", "after_auto"))
    labels = results.get("labels", {})
    sim = lambda s: s and s["simulate_s"]["min"]  # noqa: E731
    b8 = lambda s: s and _ratio(s["batch8_s"]["min"], s["simulate_s"]["min"])  # noqa: E731
    grow = lambda g: g and g["rows"][0]  # noqa: E731
    lab = labels.get("after_auto_vs_rk4_1e-5")
    su = _get(results, "startup")
    rep = _get(results, "reproduce")
    rows = [
        ["`furuta-jax reproduce` <= 20 s from a cold start, compilation included (empty compilation cache; "
         "warm: the cache of the first run)", "86-112 s (before batching); 24 s cold, 16 s warm (7 programs)",
         f"{_f(rep and rep['cold_s']['min'])} s cold, {_f(rep and rep['warm_s']['min'])} s warm"
         + ("" if not rep else "; Table 1 equal" if rep["tables_equal"] else "; **Table 1 differs**"),
         "yes" if rep and rep["cold_s"]["min"] <= 20 and rep["tables_equal"] else "**no**"],
        ["one 20 s trajectory (Lawson RK4, dt 1e-3 s), warm, <= 0.1 s", f"{_f(sim(sb))} s", f"{_f(sim(sa))} s",
         "yes" if sim(sa) is not None and sim(sa) <= 0.1 else "**no**"],
        ["a batch of 8 <= 2x one trajectory's time", f"{_f(b8(sb))}x", f"{_f(b8(sa))}x", "yes" if b8(sa) and b8(sa) <= 2 else "**no**"],
        ["default 128 x 128 map <= 10 s (compilation included), >= 99.5 % labels equal to RK4 at 1e-5 s",
         f"{_f(mb and mb['time_to_map_s'])} s (dt 1e-3 s)",
         f"{_f(mauto and mauto['time_to_map_s'])} s (dt {_f(mauto and mauto['dt'])} s by the rule); "
         f"{_f(m3 and m3['time_to_map_s'])} s at dt 1e-3 s; labels {_f(lab and 100 * lab['equal_fraction'], 4)} % of {lab and lab['points']}",
         "yes" if mauto and mauto["time_to_map_s"] <= 10 and lab and lab["equal_fraction"] >= 0.995 else "**no**"],
        ["value_and_grad <= 4x the forward pass at 64 rollouts x 20 s, peak RSS <= 2 GB",
         f"{_f(gb and grow(gb)['ratio'])}x, {_f(gb and grow(gb)['peak_rss_mb'])} MB",
         f"{_f(ga and grow(ga)['ratio'])}x, {_f(ga and grow(ga)['peak_rss_mb'])} MB",
         "yes" if ga and grow(ga)["ratio"] <= 4 and grow(ga)["peak_rss_mb"] <= 2048 else "**no**"],
        ["per-step cost next to numba's Lawson RK4 step (ns per trajectory-step, 1 thread / 1 device, N = 1 / N = 1024)",
         f"{_f(sb and sb['ns_per_step_single'])} / {_f(sb and sb['n1024']['ns_per_traj_step']['min'])}",
         f"{_f(sa and sa['ns_per_step_single'])} / {_f(sa and sa['n1024']['ns_per_traj_step']['min'])}; numba "
         f"{_f(_numba(results, 'lawson_rk4', 1))} / {_f(_numba(results, 'lawson_rk4', 1024))}"
         + (report_startup.step_summary(su) if su else ""), "measured"],
    ]
    if su:
        rows.insert(3, report_startup.target_row(su))
    out = [
        "## Latency: one trajectory, a command from a cold start, the map's step, gradients (before and after)",
        "",
        f"Produced by `python -m benchmarks.latency` on {m['cpu']}, {m['cpu_count']} cores, started {m['started']}, "
        f"{m['wall_s'] / 60:.1f} min in all; load average {', '.join(f'{v:.1f}' for v in m['load_average_start'])} at the "
        f"start and {', '.join(f'{v:.1f}' for v in m['load_average_end'])} at the end (the machine was shared with other "
        "jobs: absolute times are inflated and noisy, before and after ran one after the other in fresh processes). "
        f"*Before*: furuta_jax of commit {m['before_commit'][:7]} (before the changes listed below), without the XLA:CPU "
        "small-loop option; *after*: this checkout as the `furuta-jax` command runs it (`furuta_jax.cli.xla_setup`). "
        "Times are the minimum over repetitions; `benchmarks/results_latency.json` holds every number.",
        "",
        table(["target", "before", "after", "met"], rows),
        "",
        "JAX devices of each task (the tasks size their blocks by platform, `benchmarks.workload.default_block`): "
        + "; ".join(sorted({f"{t['task']}: {d['count']} x {d['platform']} ({d['kind']})" for t in results["tasks"]
                            for d in [t["result"].get("jax_devices")] if d})) + ".",
    ]
    if sb or sa:
        srows = []
        for name, s in (("before", sb), ("after", sa)):
            if s:
                srows.append([name, _mmm(s["simulate_s"]), _mmm(s["rollout_s"]), _mmm(s["batch8_s"]), _f(s["ns_per_step_single"]),
                              _f(s["n1024"]["ns_per_traj_step"]["min"]), f"{s['kernels']['fusions']} / {s['kernels']['small_calls']}"])
        out += ["", "Single trajectory, 20 s, IC-(1), Lawson RK4 at dt = 1e-3 s (20,000 steps), one device:", "",
                table(["code", "simulate() (s)", "jit(rollout) (s)", "simulate_batch N = 8 (s)", "ns per step (rollout)",
                       "ns per traj-step N = 1024", "fused kernels / loops compiled as one function"], srows)]
        brows = [[name, *(_f(_ratio(s["batch_s"][k]["min"], s["simulate_s"]["min"])) + "x" for k in sorted(s["batch_s"], key=int))]
                 for name, s in (("before", sb), ("after", sa)) if s and "batch_s" in s]
        if brows:
            sizes = sorted((sa or sb)["batch_s"], key=int)
            out += ["", "`simulate_batch` of N trajectories (the same 20 s runs) over one trajectory's `simulate()`, minimum times:",
                    "", table(["code", *(f"N = {k}" for k in sizes)], brows)]
        if sb and sa:
            import numpy as np

            a, b = np.asarray(sa["metrics_ic1"]), np.asarray(sb["metrics_ic1"])
            out += ["", f"Table-1 metrics of IC-(1), after against before: largest relative difference {_f(float(np.max(np.abs(a - b) / np.abs(b))))}."]
    mrows = []
    for name, r in (("before, dt 1e-3 s", mb), ("after, dt 1e-3 s", m3), ("after, dt by the rule", mauto)):
        if r:
            mrows.append([name, r["devices"], _f(r["dt"]), _f(r["time_to_map_s"]), _f(r["second_run_s"]), _f(r["stabilized_fraction"])])
    if mrows:
        out += ["", "Default map (`furuta_jax.maps.compute_map`, 128 x 128, 10 s, NDO-SMC, varied plant, disturbances) in a "
                "fresh process, all devices; *time to map* includes tracing and compilation, *second run* is the same map again "
                "in the same process:", "", table(["code", "devices", "dt (s)", "time to map (s)", "second run (s)", "stabilized"], mrows)]
    if labels:
        out += ["", table(["labels compared", "points", "equal"], [[k, v["points"], f"{100 * v['equal_fraction']:.2f} %"] for k, v in labels.items()])]
    grows = []
    for name, g in (("before", gb), ("after", ga)):
        if g:
            r = grow(g)
            grows.append([name, r.get("chunk"), r["rollouts"], r["t_final"], _mmm(r["forward_s"]), _mmm(r["value_and_grad_s"]), _f(r["ratio"]),
                          f"{_f(r['forward_first_call_s'])} / {_f(r['grad_first_call_s'])}", _f(r["peak_rss_mb"])])
    if grows:
        out += ["", "Gradients (`benchmarks.tasks_cost.task_grad`, checkpointed chunks of the given steps; *after* with "
                "`rollout_batch`, as `tuning` runs it):", "",
                table(["code", "chunk (steps)", "rollouts", "horizon (s)", "forward (s)", "value_and_grad (s)", "ratio", "first call fwd / grad (s)",
                       "peak RSS (MB)"], grows)]
    ref = _get(results, "references")
    if ref:
        nrows = [[r["solver"], _f(r["dt"]), r["devices"], r["n"], _mmm(r["ns_per_traj_step"])] for r in ref["rows"] if r["impl"] == "numba"]
        out += ["", "numba (`benchmarks/numba_ref.py`, one trajectory per thread, state in registers), RK4 and the same Lawson "
                "RK4 step as furuta-jax's fast setting:", "", table(["solver", "dt (s)", "threads", "N", "ns per traj-step"], nrows)]
    if su:
        out += report_startup.render(su, lambda solver, n, threads: _numba(results, solver, n, threads))
    out += ["", notes.LATENCY]
    return "\n".join(out)

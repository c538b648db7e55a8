"""The throughput and accuracy sections of BENCHMARKS.md, from the results of ``benchmarks.run``
(``benchmarks/results.json``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from furuta_jax.output.markdown import table as md_table

from benchmarks import notes
from benchmarks.fmt import mmm as _mmm
from benchmarks.fmt import num as _f


def _task(results, name, devices=None):
    for t in results["tasks"]:
        if t["task"] == name and (devices is None or t["devices"] == devices) and "error" not in t["result"]:
            return t["result"]
    return None


def _tasks(results, name):
    return [t["result"] for t in results["tasks"] if t["task"] == name and "error" not in t["result"]]


def _table(header, rows):
    return md_table(header, rows)


def targets(results) -> list[dict[str, Any]]:
    """Measured value of each target of the suite against its goal."""
    acc = _task(results, "accuracy")
    labels = results.get("labels", {})
    maps = [t for t in _tasks(results, "map")]
    mp = maps[0] if maps else None
    nbm = mp.get("numba") if mp else None
    if nbm and "rk4_reference" not in nbm:
        nbm = None
    grads = _tasks(results, "grad")
    comp = _task(results, "compile")
    out = []
    # step size set by the plant
    if acc:
        rel = acc["table"]["fast"]["max_rel_change"]
        lab = labels.get("fast_float64_vs_fine", {})
        ok = rel <= 5e-3 and lab.get("equal_fraction", 0) >= 0.995
        out.append({"target": "Step size: at dt = 1e-3 s (Lawson RK4) Table 1 within 0.5 %, >= 99.5 % of the map labels equal to RK4 at 1e-5 s",
                    "measured": f"max Table 1 change {rel:.2g} ({rel * 100:.2g} %); labels {lab.get('equal_fraction', float('nan')) * 100:.2f} % equal "
                                f"({lab.get('differ', '?')} of {lab.get('points', '?')} sub-grid points differ)",
                    "met": ok})
    # forward throughput vs numba on the map workload
    if mp and nbm:
        jax_rate = mp["float64"]["traj_sim_s_per_s"]
        nb_rate = nbm["rk4_reference"]["traj_sim_s_per_s"]
        ratio = jax_rate / nb_rate
        out.append({"target": f"Throughput: forward, on the default map workload, >= 2x numba's per simulated second ({mp['devices']} cores)",
                    "measured": f"{_f(jax_rate)} vs {_f(nb_rate)} trajectory-seconds/s: {ratio:.1f}x", "met": ratio >= 2})
    # time-to-map
    if mp and nbm:
        t_jax = mp["float64"]["time_to_map_s"]
        t_nb = nbm["rk4_reference"]["full_map_estimate_s"]["median"]
        lab = labels.get("fast_float64_vs_numba_rk4_5e-5", {})
        ratio = t_nb / t_jax
        ok = ratio >= 10 and lab.get("equal_fraction", 0) >= 0.995
        out.append({"target": "Time to map: 128 x 128, 10 s, compilation included, >= 10x faster than numba at dt = 5e-5 s, >= 99.5 % equal labels",
                    "measured": f"{_f(t_jax)} s vs {_f(t_nb)} s (numba, from a {int(math.sqrt(nbm['rk4_reference']['points']))}^2 sub-grid): "
                                f"{ratio:.1f}x; labels {lab.get('equal_fraction', float('nan')) * 100:.2f} % equal",
                    "met": ok})
    # gradients
    g64 = [r for g in grads for r in g["rows"] if r["rollouts"] == 64 and r["t_final"] >= 20 and r["checkpoint"]]
    if g64:
        best = min(g64, key=lambda r: r["ratio"])
        mem = min(r["peak_rss_mb"] for r in g64)
        ok = best["ratio"] <= 4 and mem <= 2048
        out.append({"target": "Gradients: value_and_grad <= 4x the forward pass; 64 rollouts of 20 s within 2 GB peak RSS",
                    "measured": f"ratio {best['ratio']:.1f}x (checkpointed chunks of {best['chunk']} steps); peak RSS "
                                + ", ".join(f"{r['peak_rss_mb']:.0f} MB (chunks of {r['chunk']} steps)" for r in g64),
                    "met": ok})
    # compile and retrace
    if comp:
        worst = max(comp["fast"]["total_s"], comp["fast_batch64"]["total_s"], comp["rk4_reference"]["total_s"])
        rt = comp["retrace"]
        ok = worst < 5 and rt["no_retrace"] and rt["rollout_trace_count"] == 1
        out.append({"target": "Compilation: first call compiles in < 5 s; no retrace when only values change",
                    "measured": f"compile (trace + XLA) {comp['fast']['total_s']:.1f} s simulate fast, {comp['fast_batch64']['total_s']:.1f} s "
                                f"simulate_batch fast, {comp['rk4_reference']['total_s']:.1f} s RK4 reference; "
                                f"{rt['rollout_trace_count']} trace for {rt['rollout_calls']} calls with new gains/ICs/parameters, "
                                f"simulate caches {'unchanged' if rt['no_retrace'] else 'grew'}",
                    "met": ok})
    return out


def render(results) -> str:
    """The suite's part of BENCHMARKS.md (its ``##`` section and the ``###`` sections under it)."""
    meta = results["meta"]
    lines = ["## Throughput and accuracy", "",
             notes.INTRO.format(cpu=meta.get("cpu", "?"), cores=meta["cpu_count"], jax=meta.get("jax", "?"),
                                wall=meta.get("wall_s", 0) / 60, la0=", ".join(f"{v:.1f}" for v in meta["load_average_start"]),
                                la1=", ".join(f"{v:.1f}" for v in meta.get("load_average_end", [])), started=meta["started"]), ""]
    if meta.get("quick"):
        lines += ["**Quick run (`--quick`): small sizes, the numbers are not representative.**", ""]
    tg = targets(results)
    lines += ["### Targets", "", _table(["target", "measured", "met"], [[t["target"], t["measured"], "yes" if t["met"] else "**no**"] for t in tg]), ""]
    lines += [notes.TARGET_NOTES, ""]

    # Before / after
    base = {t["variant"]: t for t in _tasks(results, "baseline")}
    if "before" in base and "after" in base:
        lines += ["### The hot loop before and after", "", notes.BASELINE, ""]
        after = {(r["solver"], r["n"]): r for r in base["after"]["rows"]}
        body = []
        for r in base["before"]["rows"]:
            q = after.get((r["solver"], r["n"]))
            if not q:
                continue
            m0, m1 = np.asarray(r["metrics_ic0"]), np.asarray(q["metrics_ic0"])
            rel = float(np.max(np.abs(m1 - m0) / np.abs(m0)))
            body.append([f"{r['solver']} {r['dt']:g}", r["n"], _mmm(r["ns_per_traj_step"]), _mmm(q["ns_per_traj_step"]),
                         f"{r['ns_per_traj_step']['median'] / q['ns_per_traj_step']['median']:.1f}x",
                         f"{r['first_call_s']:.1f} / {q['first_call_s']:.1f}", f"{rel:.1g}"])
        lines += [_table(["solver, dt", "N", "before: ns per traj-step", "after: ns per traj-step", "speed-up", "first call before / after (s)",
                          "metrics rel. difference"], body), ""]

    # Throughput
    rows = []
    for t in _tasks(results, "throughput") + _tasks(results, "references"):
        for r in t["rows"]:
            rows.append(r)
    if rows:
        lines += ["### Forward throughput", "", notes.THROUGHPUT, ""]
        numba = {r["n"]: r for r in rows if r["impl"] == "numba"}
        hdr = ["implementation", "solver, dt", "dtype", "devices / threads", "N", "ns per trajectory-step", "traj x sim-s per s", "vs numba (per sim-s)"]
        body = []
        for r in sorted(rows, key=lambda r: (r["impl"] != "furuta_jax", r["impl"], r["solver"], r["dtype"], r["devices"], r["n"])):
            nb = numba.get(r["n"])
            ratio = f"{r['traj_sim_s_per_s'] / nb['traj_sim_s_per_s']:.2f}x" if nb and r["impl"] != "numba" else "-"
            body.append([r["impl"], f"{r['solver']} {r['dt']:g}", r["dtype"], r["devices"], r["n"], _mmm(r["ns_per_traj_step"], 1, 3),
                         _f(r["traj_sim_s_per_s"]), ratio])
        lines += [_table(hdr, body), ""]
    sp = _task(results, "scipy")
    if sp:
        lines += ["#### scipy `solve_ivp`", "", notes.SCIPY, "",
                  _table(["method", "horizon (s)", "trajectories", "s per simulated s per trajectory", "RHS evaluations"],
                         [[r["method"], r["t_final"], r["n_traj"], _mmm(r["s_per_sim_s_per_traj"]), r.get("nfev", "-")] for r in sp["rows"]]), ""]

    # Accuracy
    acc = _task(results, "accuracy")
    if acc:
        lines += ["### Accuracy next to the speed", "", notes.ACCURACY.format(T=acc["table_t"]), ""]
        body = []
        for name, row in acc["table"].items():
            m = row["metrics"]
            body.append([name, f"{row['solver']} {row['dt']:g}", row["dtype"], "/".join(row["status"]), _f(m[0][0][3], 5), _f(m[0][1][3], 5),
                         _f(m[1][0][3], 5), _f(m[1][1][3], 5), f"{row['max_rel_change']:.2g}", _f(row["wall_s"])])
        lines += [_table(["setting", "solver, dt", "dtype", "status IC1/IC2", "IC1 ITSE phi1", "IC1 ITSE phi2", "IC2 ITSE phi1", "IC2 ITSE phi2",
                          "max rel. change of the 16 metrics vs fine", "wall (s)"], body), ""]
        lab = results.get("labels", {})
        if lab:
            lines += ["Map labels on shared sub-grids of the default map:", "",
                      _table(["comparison", "points", "equal", "differ"],
                             [[k, v["points"], f"{v['equal_fraction'] * 100:.2f} %", v["differ"]] for k, v in lab.items()]), ""]
        chk = acc["reference_checks"]
        lines += [notes.REFERENCE_CHECK.format(t=acc["check_t"]), "",
                  _table(["reference", "status equal", "max rel. metric difference"],
                         [[k, v.get("status_equal", "-"), _f(v.get("max_rel_diff"))] for k, v in chk.items()]), ""]

    # Maps
    mp = _tasks(results, "map")
    if mp:
        m = mp[0]
        nbm = m.get("numba") if "rk4_reference" in m.get("numba", {}) else None
        lines += ["### Time to map", "", notes.MAP, ""]
        body = [[f"furuta_jax Lawson RK4 1e-3 {d}", m["devices"], m["points"], _f(m[d]["time_to_map_s"]), _f(m[d]["compile_s"]), _mmm(m[d]["run_s"]),
                 _f(m[d]["points_per_s"]), _f(m[d]["ns_per_traj_step"]), f"{m[d]['stabilized_fraction']:.3f}"] for d in ("float64", "float32")]
        if nbm:
            for name in ("rk4_reference", "fine"):
                r = nbm[name]
                body.append([f"numba RK4 {r['dt']:g} ({int(math.sqrt(r['points']))}^2 sub-grid)", nbm["threads"], r["points"],
                             f"{_mmm(r['full_map_estimate_s'])} (est.)", f"{_f(nbm['compile_s'])} (not counted)", _mmm(r["wall_s"]),
                             _f(r["points"] / r["wall_s"]["median"]), "-", f"{r['stabilized_fraction']:.3f}"])
        g = m["grid"]
        lines += [_table(["implementation", "devices / threads", "points run", f"time to {g}^2 map (s)", "compile (s)", "run (s)", "points/s",
                          "ns per traj-step", "stabilized"], body), ""]

    # Gradients
    gr = [r for g in _tasks(results, "grad") for r in g["rows"]]
    if gr:
        lines += ["### Gradients", "", notes.GRAD, ""]
        lines += [_table(["rollouts", "horizon (s)", "checkpoint", "forward (s)", "value_and_grad (s)", "ratio", "compile fwd / grad (s)", "peak RSS (MB)"],
                         [[r["rollouts"], r["t_final"], f"chunks of {r['chunk']} steps" if r["checkpoint"] else "none", _mmm(r["forward_s"]), _mmm(r["value_and_grad_s"]),
                           f"{r['ratio']:.1f}", f"{r['forward_first_call_s']:.1f} / {r['grad_first_call_s']:.1f}", f"{r['peak_rss_mb']:.0f}"] for r in gr]), ""]

    comp = _task(results, "compile")
    if comp:
        lines += ["### Compile time and retracing", "", notes.COMPILE, ""]
        body = [[k, _f(v.get("first_call_s")), _f(v.get("run_s")), _f(v["trace_lower_s"]), _f(v["compile_s"]), _f(v["total_s"])]
                for k, v in comp.items() if isinstance(v, dict) and "total_s" in v]
        lines += [_table(["program", "first call (s)", "later call (s)", "trace + lower (s)", "XLA compile (s)", "compile total (s)"], body), ""]
        rt = comp["retrace"]
        lines += [f"Retrace check: `jax.jit` around `rollout` traced {rt['rollout_trace_count']} time(s) for {rt['rollout_calls']} calls "
                  f"with new gains, Omega, ICs and plant parameters; the jit caches of `simulate` / `simulate_batch` "
                  f"were {rt['simulate_cache_before_after'][:2]} before and {rt['simulate_cache_before_after'][2:]} after such calls.", ""]
    lines += [notes.CLOSING, ""]
    failed = [t for t in results["tasks"] if "error" in t["result"]]
    if failed:
        lines += ["### Failed tasks", ""] + [f"- {t['task']} (devices={t['devices']}): exit {t['result'].get('returncode')}" for t in failed] + [""]
    return "\n".join(lines)

"""The scale section of BENCHMARKS.md: the gradient's checkpoint schedule, the step, a million initial
states (``benchmarks/results_scale.json``) and the device script's rows (``benchmarks/results_device_*.json``,
``python -m benchmarks.gpu``), CPU and accelerator side by side."""

from __future__ import annotations

from furuta_jax.output.markdown import table

from benchmarks import notes_scale
from benchmarks.fmt import num as _f

OLD, NEW, NEW_CMD = "before, from Python", "default, from Python", "default, command"
"""The step's settings (benchmarks/step_variants.py) the targets table compares."""
HEADING = "## Scale: the gradient's schedule, the step, a million initial states, devices"


def _load(load) -> str:
    return ", ".join(f"{v:.1f}" for v in load) if load else "-"


def _gradients(g) -> list[str]:
    if not g:
        return []
    rows = [[r["code"], r["schedule"], _f(r.get("block")), _f(r["fwd"]), _f(r["vg"]), _f(r["ratio"]),
             _f(r.get("fwd_cpu")), _f(r.get("vg_cpu")), _f(r.get("cpu_ratio")),
             _f(r.get("temp_mb")), _f(r.get("rss_mb")), _load([r["load"]] if "load" in r else None)] for r in g["rows"]]
    return [f"Gradient of the summed ITSE through `rollout_batch` as a user calls it (`jax.value_and_grad`, "
            f"{g['rollouts']} rollouts x {_f(g['t_final'])} s, Lawson RK4 at dt = 1e-3 s, one core (`taskset -c 0`), "
            f"{g['flags']}; `benchmarks/grad_schedule.py`, the variants one after the other in one process per code, "
            "minimum of the repetitions; *XLA temp*: the compiled gradient's temporary buffers):",
            table(["code", "schedule", "chunk (steps)", "forward (s)", "value_and_grad (s)", "ratio", "forward CPU (s)",
                   "value_and_grad CPU (s)", "CPU ratio", "XLA temp (MB)",
                   "peak RSS (MB)", "load (1 min)"], rows)]


def _step_cell(step: dict, setting: str, form: str, n: str = "1024", key: str = "cpu_ns"):
    try:
        return step["runs"][setting]["sizes"][n]["forms"][form][key]
    except (KeyError, TypeError):
        return None


def _steps(step: dict) -> list[str]:
    if not step or "runs" not in step:
        return []
    sizes = list(next(iter(step["runs"].values()))["sizes"])
    rows = []
    for setting, r in step["runs"].items():
        b8 = r.get("batch8", {})
        for i, form in enumerate(r["sizes"]["1024"]["forms"]):
            diff = step.get("vs_before", {}).get(f"{setting} / {form}", {})
            auto = [n for n in sizes if r["sizes"][n].get("auto_fused")]
            rows.append([setting, form, *[_f(_step_cell(step, setting, form, n) or _step_cell(step, setting, "loop", n))
                                          if n == "1" else _f(_step_cell(step, setting, form, n)) for n in sizes],
                         _f(_step_cell(step, setting, form, key="wall_ns")), _f(_step_cell(step, setting, form, key="compile_s")),
                         f"{_f(b8.get('ratio_cpu'))} / {_f(b8.get('ratio_wall'))}" if i == 0 else "",  # the route simulate_batch takes
                         ("N = " + ", ".join(auto) if auto else "none") if i == 0 and "fused" in r["sizes"]["1024"]["forms"] else "",
                         f"{diff['max_rel_diff_metrics']:.1e}" if diff else "-", "yes" if diff.get("status_equal") else "no",
                         _load(r.get("load"))])
    for key, n in (("c_ns_8", "8"), ("c_ns", "1024")):
        c = step.get(key)
        if c:
            cells = [f"{_f(c['scalar'])} / {_f(c['simd'])}" if m == n else "-" for m in sizes]
            rows.append([f"C program at N = {n}, scalar / SIMD lanes (wall of its loop, 1 thread)", "-", *cells,
                         f"{_f(c['scalar'])} / {_f(c['simd'])}" if n == "1024" else "-", "-", "-", "-", "-", "-",
                         _load(step.get("load"))])
    return ["The closed-loop step by route (`benchmarks/step_variants.py`: each setting in its own "
            "process, one after the other, pinned to one core; forms of one setting compiled side by side and called "
            f"in turns, least of {step.get('reps', '-')} repetitions; NDO-SMC, the paper's varied plant, disturbances, "
            f"Lawson RK4 at 1e-3 s; N = 256 and 1024 over {step.get('steps', '-')} steps, N = 64 over 4x, N = 1 and 8 "
            "over 10x as many (N = 1: the single-trajectory `rollout` program, never fused); "
            "*batch of 8 / one*: `simulate_batch` of 8 against `simulate()` of one 20 s trajectory, CPU / wall; "
            "*fused by default*: the sizes whose `simulate_batch` of 20 s trajectories takes the fused form; "
            "*metrics vs before*: the N = 1024 metrics against *before, from Python*'s):",
            table(["setting", "stages", *[f"CPU ns per traj-step, N = {n}" if n == sizes[0] else f"N = {n}" for n in sizes],
                   "wall ns, N = 1024", "compile N = 1024 (s)", "batch of 8 / one", "fused by default",
                   "metrics vs before (rel.)", "statuses equal", "load"], rows)]


def _tiles(t: dict) -> list[str]:
    """The fused step by batch size, tiled or whole, vectorised or libm log (``benchmarks/step_variants_tiles.py``)."""
    if not t or "sizes" not in t:
        return []
    forms = [f for f in ("tiled", "whole", "tiled, libm log", "whole, libm log") if any(f in r["forms"] for r in t["sizes"].values())]

    def against(r: dict) -> str:
        def one(f, v):
            same = "bit-equal" if v["bit_equal"] else f"{v['max_rel_diff_metrics']:.1e}"
            return f"{f}: {same}" + ("" if v["status_equal"] else " (statuses differ)")

        reference = "whole, libm log" if "whole, libm log" in r["forms"] else "whole"
        return ", ".join(one(f, v) for f, v in r["forms"].items() if f != reference)

    rows = [[f"{int(n):,}", f"{r['tiles'][0]} x {r['tiles'][1]}",
             *[_f(r["forms"][f]["cpu_ns"]) if f in r["forms"] else "-" for f in forms], against(r)]
            for n, r in t["sizes"].items()]
    return ["The fused step by batch size (`benchmarks/step_variants_tiles.py`: one process pinned to one core, the "
            f"forms compiled side by side and called in turns, least of {t.get('reps', '-')}; about "
            f"{t.get('work', 0):,} trajectory-steps a call; *tiled*: the lanes in tiles of at most "
            f"{t.get('tile_lanes', '-')} (the default), *whole*: the batch as one tile; *libm log*: `jnp.log` in the "
            "power-rate term (the step before); *results*: metrics and final states against *whole* (at N = 1024: "
            f"*whole, libm log*), max. relative; load {_load(t.get('load'))} at the start, {_load(t.get('load_end'))} "
            "at the end):",
            table(["N", "tiles", *[f"CPU ns per traj-step, {f}" if i == 0 else f for i, f in enumerate(forms)],
                   "results"], rows)]


def _maps(s) -> list[str]:
    maps = s.get("maps", {})
    if not maps:
        return []
    rows = []
    for key in sorted(maps, key=int):
        r = maps[key]
        wall = r.get("wall_s")
        note = ""
        if "first" in r:
            f = r["first"]
            note = (f"stopped (SIGINT) at {f.get('chunks_saved')} of {f.get('chunks_total')} batches after {_f(f['wall_s'])} s, "
                    + (f"then `--resume` {_f(r['resume']['wall_s'])} s" if "resume" in r else "resume not finished"))
        rows.append([f"{key} x {key}", f"{r['points']:,}", _f(wall), _f(r.get("us_per_point")), _f(r.get("cpu_s")),
                     _f(r.get("cpu_us_per_point")), _f(r.get("peak_rss_mb")),
                     _f(r.get("stabilized_fraction") and 100 * r["stabilized_fraction"], 4), note,
                     _load(r.get("load_start") or r.get("first", {}).get("load_start"))])
    out = ["`furuta-jax map --grid N --controller ndo_smc` (10 s, the step-size rule's dt, both cores as devices) in a "
           "fresh process under `/usr/bin/time -v`, compilation included (`benchmarks/scale.py`, one after the other; "
           "*CPU*: user + system seconds of the process, the figure the other jobs on the machine inflate least):",
           table(["grid", "points", "wall (s)", "wall us per point", "CPU (s)", "CPU us per point", "peak RSS (MB)",
                  "stabilized (%)", "interrupt and resume",
                  "load at start (1, 5, 15 min)"], rows)]
    c = s.get("c_agreement")
    if c:
        out.append(f"Labels of the 1024 x 1024 map on its 1/64 sub-grid (every {c['stride']}th point of each axis, "
                   f"{c['points']:,} points) against the C brute force ({c['c_solver']}, dt = {c['c_dt']:g} s, SIMD lanes, "
                   f"{c['c_threads']} threads, {_f(c['c_process_s'])} s): **{100 * c['equal_fraction']:.2f} %** equal "
                   f"({c['differ']} differ).")
    return out


def _devices(devices: dict) -> list[str]:
    if not devices:
        return []
    names = sorted(devices, key=lambda k: (k != "cpu", k))
    sizes = sorted({r["n"] for d in devices.values() for r in d.get("per_step", []) if isinstance(r, dict) and "n" in r})
    rows = []
    for name in names:
        d = devices[name]
        m = d["meta"]
        steps = {r["n"]: r for r in d.get("per_step", []) if isinstance(r, dict) and "n" in r}
        mp, tu = d.get("map", {}), d.get("tuning_step", {})
        rows.append([f"{m['platform']} ({m['device_kind']}, {m['device_count']})",
                     *[_f(steps[n]["ns_per_traj_step"]) if n in steps else "-" for n in sizes],
                     f"{_f(mp.get('wall_s'))} s ({mp.get('grid', '-')}^2)" if "wall_s" in mp else mp.get("skipped", mp.get("error", "-"))[:60],
                     f"{_f(tu['value_and_grad_s']['min'])} s, {_f(tu['ratio'])}x forward" if "ratio" in tu else
                     tu.get("skipped", tu.get("error", "-"))[:60],
                     _f(m.get("wall_s")), _load(m.get("load_average_start"))])
    return ["`python -m benchmarks.gpu` on each platform it has run on (ns per trajectory-step of the jitted "
            "`rollout_batch`, Lawson RK4 at dt = 1e-3 s; the 1024 x 1024 map through `maps.compute_map`, compilation "
            "included; one tuning step, 64 cases x 20 s, warm):",
            table(["platform", *[f"N = {n:,}" for n in sizes], "map", "tuning step", "script (s)", "load at start"], rows)]


def _row(g, code, pred):
    for r in (g or {}).get("rows", []):
        if r["code"] == code and pred(r):
            return r
    return None


def _targets(s: dict, devices: dict) -> list[str]:
    g = s.get("gradients")
    before = _row(g, "before", lambda r: True)
    after = _row(g, "after", lambda r: r["chunk"] is None and not r["checkpoint"])
    ratio = lambda r: r and f"{_f(r['ratio'])}x wall, {_f(r.get('cpu_ratio'))}x CPU"  # noqa: E731
    mem = lambda r: r and f"XLA temp {_f(r.get('temp_mb'))} MB, peak RSS {_f(r.get('rss_mb'))} MB"  # noqa: E731
    met_g = after and max(after["ratio"], after.get("cpu_ratio") or 0) <= 4 and (after.get("rss_mb") or 0) <= 1024
    fast = _row(s.get("gradients_fast_loops"), "after", lambda r: r["chunk"] is None and not r["checkpoint"])
    step = s.get("step", {})
    cell = lambda setting, form, key="cpu_ns": _step_cell(step, setting, form, key=key)  # noqa: E731
    c_simd = (step.get("c_ns") or {}).get("simd")
    vs_c = lambda v: f" ({_f(v / c_simd)}x C's wall)" if v and c_simd else ""  # noqa: E731
    b8 = lambda setting: ((step.get("runs") or {}).get(setting) or {}).get("batch8") or {}  # noqa: E731
    fused = cell(NEW, "fused")
    m = s.get("maps", {}).get("1024")
    c = s.get("c_agreement")
    rows = [["value_and_grad <= 4x the forward pass, 64 x 20 s through `rollout_batch` as called by default, "
             "peak memory <= 1 GB", f"{ratio(before) or '-'}; {mem(before) or '-'}", f"{ratio(after) or '-'}; {mem(after) or '-'}",
             "yes" if met_g else "**no**"],
            ["the same with the `furuta-jax` command's XLA:CPU loop option, as `tune` runs it (*before*: the "
             "tuner's `checkpoint=True` with chunks of 100 steps, this code; *after*: the default schedule)",
             ratio(_row(s.get("gradients_fast_loops"), "after", lambda r: r["checkpoint"])) or "-",
             f"{ratio(fast) or '-'}; {mem(fast) or '-'}",
             "yes" if fast and max(fast["ratio"], fast.get("cpu_ratio") or 0) <= 4 else "**no**"],
            ["per trajectory-step at N = 1024, one core, <= 85 ns (2x the C SIMD program's Lawson step, 42.1 ns; "
             f"here, side by side: {_f(c_simd)} ns wall at this load), by default",
             f"from Python {_f(cell(OLD, 'loop'))} ns CPU, {_f(cell(OLD, 'loop', 'wall_ns'))} ns wall"
             f"{vs_c(cell(OLD, 'loop', 'wall_ns'))}; the command {_f(cell(NEW_CMD, 'loop'))} ns CPU",
             f"{_f(fused)} ns CPU, {_f(cell(NEW, 'fused', 'wall_ns'))} ns wall{vs_c(cell(NEW, 'fused', 'wall_ns'))} "
             f"from Python, {_f(cell(NEW_CMD, 'fused'))} ns CPU, {_f(cell(NEW_CMD, 'fused', 'wall_ns'))} ns wall"
             f"{vs_c(cell(NEW_CMD, 'fused', 'wall_ns'))} from the command (the fused route `simulate_batch` and the maps take "
             f"for large batches; a differentiated or small batch: {_f(cell(NEW, 'loop'))} ns CPU)",
             "yes" if fused and fused <= 85 and c_simd and cell(NEW, "fused", "wall_ns") <= 2 * c_simd else
             ("<= 85 ns yes; 2x the C program in the same run **no**" if fused and fused <= 85 else "**no**")],
            ["a batch of 8 <= 2x one trajectory's time (`simulate_batch` against `simulate()`, 20 s)",
             f"{_f(b8(OLD).get('ratio_cpu'))}x CPU, {_f(b8(OLD).get('ratio_wall'))}x wall (from Python)",
             f"{_f(b8(NEW).get('ratio_cpu'))}x CPU, {_f(b8(NEW).get('ratio_wall'))}x wall",
             "yes" if b8(NEW) and max(b8(NEW)["ratio_cpu"], b8(NEW)["ratio_wall"]) <= 2 else
             ("yes (CPU time), **no** (wall)" if b8(NEW) and b8(NEW)["ratio_cpu"] <= 2 else "**no**")],
            ["`furuta-jax map --grid 1024` (1,048,576 points, 10 s) on this 2-core machine, memory bounded by the batch, "
             "`--resume` after an interrupt at 50 %", "-",
             f"{_f(m and m.get('wall_s'))} s wall, {_f(m and m.get('cpu_s'))} s CPU, peak RSS {_f(m and m.get('peak_rss_mb'))} MB"
             if m else "-", "yes" if m and m.get("stabilized_fraction") is not None else "**no**"],
            ["labels of that map against the C brute force on a 1/64 sub-grid >= 99.5 %", "-",
             f"{100 * c['equal_fraction']:.2f} % of {c['points']:,}" if c else "-",
             "yes" if c and c["equal_fraction"] >= 0.995 else "**no**"],
            ["`benchmarks/gpu.py` on an accelerator, under 8 minutes", "-",
             ", ".join(f"{k}: {_f(v['meta'].get('wall_s'))} s" for k, v in devices.items()) or "not run (no accelerator lent)",
             "yes" if any(k != "cpu" and v["meta"].get("wall_s", 1e9) < 480 for k, v in devices.items()) else "**no** (not run)"]]
    return [table(["target", "before", "after", "met"], rows)]


def render(scale: dict | None, devices: dict) -> str:
    """The section from the scale results (may be None) and the device files by platform."""
    parts = [HEADING, notes_scale.SCALE]
    if scale:
        m = scale.get("meta", {})
        parts.append(f"Measured on {m.get('cpu', 'this machine')}, {m.get('cpu_count', '-')} cores, shared with other jobs "
                     "(the load averages are next to the figures): every time is an upper bound.")
        parts += _targets(scale, devices)
        parts += _gradients(scale.get("gradients"))
        parts += _gradients(scale.get("gradients_fast_loops"))
        parts += _steps(scale.get("step", {}))
        parts += _tiles(scale.get("step_tiles", {}))
        parts += _maps(scale)
    parts += _devices(devices)
    return "\n\n".join(p.strip("\n") for p in parts)

"""Run one benchmark task in a fresh process (shared by ``benchmarks.run`` and ``benchmarks.latency``)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_task(name: str, devices: int, args: dict, log, *, fast_loops: bool = True, code: str | None = None) -> dict:
    """Run the task ``name`` of :mod:`benchmarks.tasks` in a fresh process and return its result.

    ``devices``: the number of XLA host devices; ``fast_loops``: with the XLA:CPU small-loop option
    (:mod:`furuta_jax.cli.xla_setup`, as the furuta-jax command runs); ``code``: a folder whose
    ``furuta_jax`` package replaces this checkout's (an earlier commit, for before and after).
    A failed task gives ``{"error": ..., "returncode": ..., "wall_s": ...}``.
    """
    env = dict(os.environ)
    flags = [f for f in env.get("XLA_FLAGS", "").split() if "xla_force_host_platform_device_count" not in f]
    if devices > 1:
        flags.append(f"--xla_force_host_platform_device_count={devices}")
    env["XLA_FLAGS"] = " ".join(flags)
    if fast_loops and env.get("FURUTA_JAX_FAST_LOOPS", "1") != "0":
        from furuta_jax.cli.xla_setup import _with_option, fast_loops_enabled

        if not fast_loops_enabled(env["XLA_FLAGS"]):
            env["XLA_FLAGS"] = _with_option(env["XLA_FLAGS"])
    elif not fast_loops:
        env["XLA_FLAGS"] = " ".join(f for f in flags if "small_while_loop" not in f)
        env["FURUTA_JAX_FAST_LOOPS"] = "0"  # else ``import furuta_jax`` adds the option itself
    env["PYTHONPATH"] = os.pathsep.join([*([code] if code else []), str(ROOT), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, "-m", "benchmarks.tasks", name, json.dumps(args)]
    t0 = time.perf_counter()
    # From a neutral folder when another furuta_jax is to be imported (python -m puts the cwd first).
    proc = subprocess.run(cmd, cwd=tempfile.gettempdir() if code else ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    lines = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        log(f"  task {name} failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
        return {"error": proc.stderr[-3000:], "returncode": proc.returncode, "wall_s": wall}
    out = json.loads(lines[-1][len("RESULT "):])
    out["process_wall_s"] = wall
    return out


def cpu_name() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def finish(results: dict, t_start: float, path: Path, *, render, no_write: bool, rewrite_page: bool, log) -> int:
    """End a suite's run: stamp its wall time and the load average; print its section (``render``, with
    ``no_write``) or write ``path`` and, with ``rewrite_page``, BENCHMARKS.md (:mod:`benchmarks.report`)."""
    results["meta"]["wall_s"] = time.perf_counter() - t_start
    results["meta"]["load_average_end"] = list(os.getloadavg())
    if no_write:
        print(render(results))
        return 0
    path.write_text(json.dumps(results, indent=1) + "\n")
    wrote = str(path)
    if rewrite_page:
        from benchmarks import report

        report.write()
        wrote = f"{report.REPORT} and {path}"
    log(f"wrote {wrote} ({results['meta']['wall_s']:.0f} s)")
    return 0

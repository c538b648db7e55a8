"""The tuning section of BENCHMARKS.md: each tuning experiment's time to its stopping rule
(``experiments/results/tune_timing.json``, ``python -m experiments.tune_timing``) and the cost of one
CMA-ES generation of the 2 N m experiment (``benchmarks/results_tune.json``,
``python -m benchmarks.tune_generations``)."""

from __future__ import annotations

from furuta_jax.output.markdown import table

from benchmarks.fmt import num as _f

HEADING = "## Tuning: time per experiment and per generation"

PROSE = """\
Each experiment of the tuning targets, run to its stopping rule (converged, stalled or its rollout
budget) from `config.json` to the stop, compile included, against the goal of 3 minutes on 2 cores.
Measured on the shared 2-core machine: every wall time is an upper bound, the load average is beside
it, and the CPU seconds of the process are the figure other jobs inflate least. The losses do not
depend on the load (repeated runs give the same gains)."""


def _load(v) -> str:
    return ", ".join(f"{x:.1f}" for x in v) if v else "-"


def _met(v) -> str:
    return "-" if v is None else ("yes" if v else "**no**")


def _experiments(timing: dict) -> str:
    goal = timing.get("goal_s", 180.0)
    rows = []
    for name, e in timing.get("experiments", {}).items():
        to_stop = e.get("to_stop_wall_s") or e.get("run_wall_s") or None
        rows.append([f"`{name}`", e.get("search", "-"), e.get("stopped", "-"), _f(e.get("steps")), _f(e.get("rollouts"), 6),
                     _f(e.get("search_wall_s")), _f(to_stop), _f(e.get("cpu_s")), _load(e.get("load_average_start")),
                     _met(None if to_stop is None else to_stop <= goal)])
    return table(["experiment", "search", "stopped", "steps", "rollouts", "search wall (s)", "config to stop, wall (s)",
                  "CPU (s)", "load at start", f"<= {goal:.0f} s"], rows)


def _generations(gen: dict) -> str:
    runs = gen.get("runs", [])
    rows = [[r["label"], _f(r.get("devices")), _f(r.get("cases")), _f(r.get("population")),
             f"{_f(r.get('classify_cpu_s'))} / {_f(r.get('classify_wall_s'))}",
             f"{_f(r.get('first_generation_cpu_s'))} / {_f(r.get('first_generation_wall_s'))}",
             f"{_f(r.get('generation_cpu_s'))} / {_f(r.get('generation_wall_s'))}", _f(r.get("ns_per_trajectory_step_cpu")),
             _load(r.get("load_average_before"))] for r in runs]
    text = table(["code", "devices", "cases", "population", "classification CPU / wall (s)",
                  "first generation CPU / wall (s)", "a later generation CPU / wall (s)", "CPU ns per trajectory-step",
                  "load before"], rows)
    losses = [r["best_loss"] for r in runs if r.get("best_loss")]
    if len(losses) > 1:
        worst = max(abs(a - b) / max(abs(b), 1e-300) for run in losses[1:] for a, b in zip(run, losses[0]))
        text += (f"\n\nThe best loss of each generation agrees between the runs to {_f(worst)} relative "
                 f"({len(losses[0])} generations each).")
    return text


def render(timing: dict | None, generations: dict | None) -> str:
    """The section from the stored results (either may be None)."""
    parts = [HEADING, PROSE]
    if timing:
        parts.append(f"Per experiment (`{timing.get('command', 'python -m experiments.tune_timing')}`; "
                     "`experiments/results/tune_timing.json`):")
        parts.append(_experiments(timing))
    if generations:
        parts.append(f"One generation of `python -m experiments.tune_global --u-max 2`, the first 20 generations "
                     f"(`{generations.get('command', 'python -m benchmarks.tune_generations')}`, "
                     "`benchmarks/results_tune.json`; *before*: the code before the value program took the fused "
                     "route and the step-size rule's checks were batched):")
        parts.append(_generations(generations))
    return "\n\n".join(p.strip("\n") for p in parts)

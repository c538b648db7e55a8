"""The identification section of BENCHMARKS.md: the cost of the identifier's derivatives per
Levenberg-Marquardt iteration against its forward pass (``benchmarks/results_identify.json``,
``python -m benchmarks.identify_cost``)."""

from __future__ import annotations

from furuta_jax.output.markdown import table

from benchmarks import notes_identify
from benchmarks.fmt import num as _f

HEADING = "## Identification: the cost of derivatives"
FIGURES = (("forward", "forward pass: the residuals of all segments"),
           ("trial_cost", "the cost of a trial step, as the iteration evaluates it"),
           ("column", "one Jacobian column: one tangent through all segments (`jax.jvp`)"),
           ("jacobian_program", "the Jacobian's compiled program alone (13 tangents per segment)"),
           ("linearisation", "linearisation: Jacobian and normal equations' blocks, as the iteration forms them"),
           ("lm_step", "one Levenberg-Marquardt step from its start (its cost, a linearisation, the trials)"),
           ("value_and_grad", "`jax.value_and_grad` of the cost in all unknowns (reverse mode)"))
"""The measured figures (keys of a row) and their labels, in the table's order."""


def _load(load) -> str:
    return ", ".join(f"{v:.1f}" for v in load) if load else "-"


def ratio(row: dict, key: str, clock: str = "cpu", per: float = 1.0) -> float | None:
    """``key``'s time over the forward pass's (``clock``: cpu or wall), divided by ``per``."""
    try:
        return row[key][clock] / row["forward"][clock] / per
    except (KeyError, TypeError, ZeroDivisionError):
        return None


def _ms(row: dict, key: str) -> str:
    t = row.get(key)
    return f"{_f(1e3 * t['cpu'])} / {_f(1e3 * t['wall'])}" if t else "-"


def _x(v) -> str:
    return f"{_f(v)}x" if v is not None else "-"


def _targets(before: dict, after: dict) -> str:
    n = (after or before).get("tangents_per_segment", 13)
    col = lambda r: ratio(r, "linearisation", per=n)  # noqa: E731
    rows = [["gradient of the cost (`jax.value_and_grad`, reverse mode, all unknowns) <= 4x the forward pass",
             _x(ratio(before, "value_and_grad")), _x(ratio(after, "value_and_grad")),
             "yes" if (ratio(after, "value_and_grad") or 99) <= 4 else "**no**"],
            [f"the iteration's Jacobian per column (its linearisation over {n} forward passes: forward mode, "
             f"{n} tangents per segment) <= 4x", _x(col(before)), _x(col(after)),
             "yes" if (col(after) or 99) <= 4 else "**no**"],
            ["the whole linearisation (Jacobian and normal equations) against one forward pass (no target: "
             f"bounded below by the {n} tangents)", _x(ratio(before, "linearisation")),
             _x(ratio(after, "linearisation")), "-"]]
    return table(["target (CPU seconds' ratio)", "before", "after", "met"], rows)


def _runs(data: dict) -> str:
    """How the figures were timed (older results: least of ``reps`` calls, one process per code)."""
    if not data.get("rounds"):
        return f"one after the other, least of {data.get('reps')} calls after a first"
    return (f"{data.get('processes')} processes per code, the codes alternating; in each, {data.get('rounds')} rounds "
            f"of every figure in turn, {data.get('reps')} calls each, after a first; per figure the least over all of a "
            "code's calls")


def render(data: dict | None) -> str:
    """The section from the stored results (None: the prose only)."""
    parts = [HEADING, notes_identify.IDENTIFY]
    rows = (data or {}).get("rows", {})
    before, after = rows.get("before") or {}, rows.get("after") or {}
    if not (before or after):
        return "\n\n".join(p.strip("\n") for p in parts)
    r = after or before
    parts.append(f"The problem of `experiments/identify_synthetic.py`: {r['segments']} segments of {r['samples']} samples "
                 f"(segments of {_f(data.get('segment_s'))} s, RK4 with {data.get('substeps')} step per sample), "
                 f"{r['residuals']:,} residuals, {r['unknowns']} unknowns (9 of the plant, 4 per segment); "
                 f"`benchmarks/identify_cost.py` on {data.get('cpu', '-')}, each code in its own process pinned to one "
                 f"core, {_runs(data)}; *before*: main at {data.get('before_commit')}. Times in ms, CPU / wall; "
                 f"ratios of CPU seconds (wall in brackets):")
    parts.append(_targets(before, after))
    per = data.get("ratios") or {}
    if per:
        parts.append("The gradient over the forward pass in each process: "
                     + "; ".join(f"{code} {', '.join(_x(v) for v in per.get(code, []))}" for code in ("before", "after")) + ".")
    body = []
    for key, label in FIGURES:
        body.append([label, _ms(before, key), _x(ratio(before, key)) + f" ({_x(ratio(before, key, 'wall'))})",
                     _ms(after, key), _x(ratio(after, key)) + f" ({_x(ratio(after, key, 'wall'))})"])
    for key, label in (("fit_warm_s", "`fit` of the two runs, 4 starts, compiled (wall s)"),
                       ("fit_first_s", "the same, first in a fresh process, compilation included (wall s)")):
        body.append([label, _f(before.get(key)), "-", _f(after.get(key)), "-"])
    mem = lambda r: "/".join(_f((r.get("temp_mb") or {}).get(k)) for k in ("forward", "jacobian", "value_and_grad"))  # noqa: E731
    body.append(["XLA temporaries, forward / Jacobian / gradient (MB); peak RSS (MB)",
                 f"{mem(before)}; {_f(before.get('rss_mb'))}", "-", f"{mem(after)}; {_f(after.get('rss_mb'))}", "-"])
    comp = lambda r: (r.get("compiles") or {}).get("warm_fit")  # noqa: E731
    body.append(["programs compiled by a second `fit` of the same shapes", _f(comp(before)), "-", _f(comp(after)), "-"])
    body.append(["Levenberg-Marquardt steps of the best start; load average (1, 5, 15 min) at start",
                 f"{_f(before.get('fit_steps'))}; {_load(before.get('load_start'))}", "-",
                 f"{_f(after.get('fit_steps'))}; {_load(after.get('load_start'))}", "-"])
    parts.append(table(["figure", "before (ms)", "before / forward", "after (ms)", "after / forward"], body))
    if before.get("fit_kappa") and after.get("fit_kappa"):
        diff = max(abs(a / b - 1) for a, b in zip(after["fit_kappa"], before["fit_kappa"]))
        se = max(abs(a / b - 1) for a, b in zip(after["fit_se"], before["fit_se"]))
        parts.append(f"The fitted combinations and friction after against before: largest relative difference "
                     f"{diff:.1e}, of their standard errors {se:.1e}.")
    return "\n\n".join(p.strip("\n") for p in parts)

"""Write BENCHMARKS.md, the whole page, from the stored results and the notes.

    python -m benchmarks.report           # rewrite BENCHMARKS.md
    python -m benchmarks.report --check   # exit 1 if BENCHMARKS.md is not what the stored results give

The page is rendered from ``benchmarks/results_latency.json`` (``python -m benchmarks.latency``),
``benchmarks/results.json`` (``python -m benchmarks.run``), ``benchmarks/results_scale.json``
(``python -m benchmarks.scale``, ``benchmarks.grad_schedule``) with ``benchmarks/results_device_*.json``
(``python -m benchmarks.gpu``), ``benchmarks/results_identify.json`` (``python -m benchmarks.identify_cost``),
``experiments/results/tune_timing.json`` (``python -m experiments.tune_timing``) with ``benchmarks/results_tune.json``
(``python -m benchmarks.tune_generations``) and the prose of ``benchmarks/notes.py``, in that order, then the history section; nothing in BENCHMARKS.md is edited by hand. Both suites
call :func:`write` when they finish, so a new run of either rewrites the whole page.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from benchmarks import notes, report_identify, report_latency, report_scale, report_suite, report_tune

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "BENCHMARKS.md"
SUITE_RESULTS = ROOT / "benchmarks" / "results.json"
LATENCY_RESULTS = ROOT / "benchmarks" / "results_latency.json"
SCALE_RESULTS = ROOT / "benchmarks" / "results_scale.json"
IDENTIFY_RESULTS = ROOT / "benchmarks" / "results_identify.json"
TUNE_TIMING = ROOT / "experiments" / "results" / "tune_timing.json"
TUNE_GENERATIONS = ROOT / "benchmarks" / "results_tune.json"
DEVICE_RESULTS = "results_device_*.json"
"""``python -m benchmarks.gpu``'s files in benchmarks/, one per platform it ran on."""


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def render(suite: dict | None, latency: dict | None, scale: dict | None = None, devices: dict | None = None,
           identify: dict | None = None, tune_timing: dict | None = None, tune_generations: dict | None = None) -> str:
    """The text of BENCHMARKS.md from the suites' results (any may be missing; ``devices``: the
    device script's results by platform; ``identify``: the identifier's derivative costs;
    ``tune_timing``, ``tune_generations``: the tuning experiments' times and a generation's cost)."""
    parts = ["# Benchmarks", notes.OVERVIEW]
    if latency is not None:
        parts.append(report_latency.render(latency))
    if suite is not None:
        parts.append(report_suite.render(suite))
    if scale is not None or devices:
        parts.append(report_scale.render(scale, devices or {}))
    if identify is not None:
        parts.append(report_identify.render(identify))
    if tune_timing is not None or tune_generations is not None:
        parts.append(report_tune.render(tune_timing, tune_generations))
    parts.append(notes.HISTORY)
    return "\n\n".join(p.strip("\n") for p in parts) + "\n"


def _devices(folder: Path) -> dict:
    out = {}
    for path in sorted(folder.glob(DEVICE_RESULTS)):
        data = _load(path)
        out[data["meta"]["platform"]] = data
    return out


def render_stored(suite: Path = SUITE_RESULTS, latency: Path = LATENCY_RESULTS, scale: Path = SCALE_RESULTS,
                  identify: Path = IDENTIFY_RESULTS, tune_timing: Path = TUNE_TIMING,
                  tune_generations: Path = TUNE_GENERATIONS) -> str:
    """:func:`render` of the results stored in the given files (the device files beside ``scale``)."""
    return render(_load(suite), _load(latency), _load(scale), _devices(scale.parent), _load(identify),
                  _load(tune_timing), _load(tune_generations))


def write(report: Path = REPORT, suite: Path = SUITE_RESULTS, latency: Path = LATENCY_RESULTS,
          scale: Path = SCALE_RESULTS) -> str:
    """Render the stored results into ``report`` and return the text."""
    text = render_stored(suite, latency, scale)
    report.write_text(text, encoding="utf-8")
    return text


def store_scale(key: str, result: dict) -> None:
    """Put ``result`` under ``key`` of :data:`SCALE_RESULTS` (written atomically, the other keys kept)
    and render BENCHMARKS.md again."""
    data = json.loads(SCALE_RESULTS.read_text()) if SCALE_RESULTS.exists() else {}
    data[key] = result
    tmp = SCALE_RESULTS.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(SCALE_RESULTS)
    write()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="compare instead of writing: exit 1 if BENCHMARKS.md differs")
    ap.add_argument("--out", type=Path, default=REPORT, help="the page to write or check (default: BENCHMARKS.md)")
    opts = ap.parse_args(argv)
    if opts.check:
        text = render_stored()
        if not opts.out.exists() or opts.out.read_text(encoding="utf-8") != text:
            print(f"{opts.out} differs from what the stored results give; run python -m benchmarks.report", file=sys.stderr)
            return 1
        return 0
    write(opts.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The start-up part of BENCHMARKS.md's latency section (benchmarks/report_startup.py) judges the
map-end-to-end target against the faster C run and renders every measured row, from a small
hand-made result."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the benchmarks package

from benchmarks import report_startup  # noqa: E402


def _stats(v):
    return {"median": v, "min": v, "max": v, "n": 1}


def _result(cold, warm, c_scalar, c_simd):
    c_map = {f"rk4_5e-05_{lay}": {"solver": "rk4", "dt": 5e-5, "steps": 200000, "layout": lay, "threads": 2,
                                  "process_s": _stats(t), "loop_s": _stats(t - 0.01), "wrapper_s": _stats(t + 0.01)}
             for lay, t in (("scalar", c_scalar), ("simd", c_simd))}
    return {"grid": 32, "threads": 2, "reps": 1,
            "map": {"points": 1024, "dt": 0.01, "solver": "lawson_rk4", "t_final": 10.0},
            "cli_s": {"cli_cold": _stats(cold), "cli_warm": _stats(warm)},
            "imports_s": {"python -c 'import furuta_jax'": _stats(1.0)},
            "c_map": c_map, "cache_after_cold": {"files": 3, "bytes": 2_000_000},
            "labels": {"cli_warm_vs_furuta_jax_map": {"points": 1024, "equal_fraction": 1.0},
                       "rk4_5e-05_simd_vs_furuta_jax_map": {"points": 1024, "equal_fraction": 1023 / 1024}},
            "step_costs": [{"impl": "c", "layout": "scalar", "solver": "lawson_rk4", "dt": 1e-3, "threads": 1, "n": 1024,
                            "steps": 2000, "ns_per_traj_step": _stats(210.0)}]}


def test_map_end_to_end_is_judged_against_the_faster_c_run():
    row = report_startup.target_row(_result(cold=6.0, warm=2.0, c_scalar=20.0, c_simd=3.0))
    assert row[-1] == "empty cache **no** (2.00x), warm yes"
    assert "20 s scalar" in row[2] and "3 s SIMD" in row[2]


def test_render_shows_labels_derived_times_and_numba():
    lines = report_startup.render(_result(6.0, 2.0, 20.0, 3.0), lambda solver, n, threads: 299.0 if n == 1024 else None)
    text = "\n".join(lines)
    assert "99.90 % of 1024" in text  # the SIMD run's labels
    assert "cost the first run 4 s" in text and "spends 1 s after" in text  # cold - warm, warm - import
    assert "| lawson_rk4 | 0.001 | scalar | 1 | 1024 | 2000 | 210 (210-210) | 299 |" in text

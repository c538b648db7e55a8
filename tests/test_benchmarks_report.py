"""BENCHMARKS.md is rendered, whole, by one program (``python -m benchmarks.report``) from the stored
results and the notes: the committed page must be exactly what the committed results give, and the
benchmark modules must not import each other in a cycle."""

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the benchmarks package

from benchmarks import report  # noqa: E402


def test_committed_results_render_the_committed_benchmarks_page():
    rendered = report.render_stored()
    committed = (ROOT / "BENCHMARKS.md").read_text(encoding="utf-8")
    assert rendered == committed, (
        "BENCHMARKS.md is not what benchmarks/results.json, benchmarks/results_latency.json and "
        "benchmarks/notes.py give: run `python -m benchmarks.report` and commit the page")


def test_check_mode_fails_on_a_page_that_differs(tmp_path):
    page = tmp_path / "BENCHMARKS.md"
    assert report.main(["--out", str(page)]) == 0
    assert report.main(["--check", "--out", str(page)]) == 0
    page.write_text(page.read_text(encoding="utf-8") + "edited by hand\n", encoding="utf-8")
    assert report.main(["--check", "--out", str(page)]) == 1


def test_page_has_both_suites_and_the_history_once():
    text = report.render_stored()
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings == ["## Latency: one trajectory, a command from a cold start, the map's step, gradients (before and after)",
                        "## Throughput and accuracy",
                        "## Scale: the gradient's schedule, the step, a million initial states, devices",
                        "## Identification: the cost of derivatives",
                        "## Tuning: time per experiment and per generation", "## History"]
    assert "<!--" not in text  # no splice markers


def _benchmark_imports() -> dict[str, set[str]]:
    graph = {}
    for path in sorted((ROOT / "benchmarks").glob("*.py")):
        name = path.stem
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module:
                if node.module == "benchmarks":
                    deps |= {a.name for a in node.names}
                elif node.module.startswith("benchmarks."):
                    deps.add(node.module.split(".")[1])
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".")[1] for a in node.names if a.name.startswith("benchmarks.")}
        graph[name] = deps - {name}
    return graph


def test_benchmark_modules_import_each_other_without_a_cycle():
    graph = _benchmark_imports()
    assert "report" in graph and "latency" in graph and "run" in graph
    state: dict[str, int] = {}

    def visit(node, path):
        if state.get(node) == 1:
            raise AssertionError("import cycle: " + " -> ".join([*path, node]))
        if state.get(node) == 2 or node not in graph:
            return
        state[node] = 1
        for dep in sorted(graph[node]):
            visit(dep, [*path, node])
        state[node] = 2

    for name in graph:
        visit(name, [])

"""The device benchmark script (``python -m benchmarks.gpu``) runs end to end on a CPU at tiny sizes
and writes what the benchmarks page renders."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the benchmarks package

from benchmarks import gpu, report_scale  # noqa: E402


@pytest.mark.slow
def test_tiny_run_writes_every_part_and_renders(tmp_path):
    out = tmp_path / "results_device_cpu.json"
    assert gpu.main(["--tiny", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["meta"]["platform"] == "cpu"
    sizes = [r["n"] for r in data["per_step"]]
    assert sizes == gpu.TINY["sizes"] and all(r["ns_per_traj_step"] > 0 for r in data["per_step"])
    assert data["map"]["points"] == gpu.TINY["grid"] ** 2 and 0 <= data["map"]["stabilized"] <= 1
    step = data["tuning_step"]
    assert step["cases"] == gpu.TINY["cases"] and step["ratio"] > 0
    text = report_scale.render(None, {"cpu": data, "gpu": {**data, "meta": {**data["meta"], "platform": "gpu",
                                                                             "device_kind": "H100"}}})
    rows = [line for line in text.splitlines() if line.startswith("| cpu") or line.startswith("| gpu")]
    assert len(rows) == 2  # CPU and accelerator side by side


def test_plans_stay_inside_their_budget_settings():
    assert gpu.FULL["sizes"] == [1000, 10_000, 100_000, 1_000_000] and gpu.FULL["grid"] == 1024
    assert gpu.FULL["budget_s"] < 8 * 60 and set(gpu.TINY) == set(gpu.FULL)

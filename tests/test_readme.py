"""README.md: its Python example runs as printed (with a shorter horizon), its links point to files
of this repository, and it stays a front door (size, the CI's test command)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", README, flags=re.M | re.S)


@pytest.mark.slow  # compiles the example's simulate, grad and vmap
def test_readme_python_example_runs(tmp_path):
    blocks = _python_blocks()
    assert len(blocks) == 1
    code = blocks[0]
    assert "t_final=5.0" in code and "jax.grad" in code and "jax.vmap" in code and "fj.simulate(" in code
    script = tmp_path / "readme_example.py"
    script.write_text(code.replace("t_final=5.0", "t_final=1.0"), encoding="utf-8")  # the same program, a shorter horizon
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert len(lines) == 3
    status, itse = lines[0].split()
    assert status in ("stabilized", "unsettled") and float(itse) > 0  # 1 s is short of settling; never an event
    d_m2, d_c1 = (float(v) for v in lines[1].split())
    assert d_m2 != 0 and d_c1 != 0
    assert lines[2].startswith("[") and lines[2].count("'") == 16  # eight statuses


def test_readme_links_point_to_files_of_the_repository():
    targets = re.findall(r"\]\(([^)\s]+)\)", README)
    assert targets
    for target in targets:
        assert not re.match(r"^[a-z]+:", target), f"README links outside the repository: {target}"
        path = target.split("#", 1)[0]
        assert path and (ROOT / path).exists(), f"README links to a missing file: {target}"


def test_readme_anchors_name_headings_of_the_linked_page():
    def slug(heading: str) -> str:
        return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")

    for path, anchor in re.findall(r"\]\(([^)#\s]+)#([^)\s]+)\)", README):
        headings = [slug(h) for h in re.findall(r"^#+ (.+)$", (ROOT / path).read_text(encoding="utf-8"), flags=re.M)]
        assert anchor in headings, f"{path} has no heading for #{anchor}"


def test_readme_is_a_front_door_with_the_ci_test_command():
    assert len(README.encode("utf-8")) <= 10_500
    assert "pytest -q -n auto --dist loadfile tests" in README
    assert "pytest -q -n auto --dist loadfile tests" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")

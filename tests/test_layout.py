"""The package's layout: subpackages in layers, imports pointing one way, no circles, old paths still importable."""

import ast
import importlib
import sys
import tomllib
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS = (
    ("_internal",),
    ("model",),
    ("status", "disturbances", "controllers"),
    ("rig",),
    ("solvers",),
    ("sim",),
    ("output",),
    ("maps", "reproduce", "tuning", "export", "envs", "identify"),
    ("cli",),
)
"""Subpackages (and top-level modules) from the bottom up: a module imports only from its own layer or below."""
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}


def _modules() -> dict[str, Path]:
    mods = {}
    for path in (ROOT / "furuta_jax").rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    for path in (ROOT / "tuning").glob("*.py"):
        mods["furuta_jax.tuning" + ("" if path.stem == "__init__" else "." + path.stem)] = path
    return mods


MODULES = _modules()


def _imports(path: Path, module_level_only: bool) -> set[str]:
    tree = ast.parse(path.read_text())
    nodes = tree.body if module_level_only else ast.walk(tree)
    out = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and node.module.startswith("furuta_jax"):
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                out.add(full if full in MODULES else node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("furuta_jax"))
    return out


def _group(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_imports_point_down_the_layers():
    upward = []
    for name, path in MODULES.items():
        group = _group(name)
        if group is None or group not in RANK:
            continue
        for target in _imports(path, module_level_only=False):
            target_group = _group(target)
            if target_group in RANK and RANK[target_group] > RANK[group]:
                upward.append(f"{name} imports {target}")
    assert not upward, "imports that point up the layers:\n" + "\n".join(sorted(upward))


def test_every_module_belongs_to_a_layer():
    groups = {_group(name) for name in MODULES} - {None}
    assert groups <= set(RANK), f"modules outside every layer: {sorted(groups - set(RANK))}"


def test_no_import_circles():
    graph = {name: {t for t in _imports(path, module_level_only=True) if t in MODULES and t != name}
             for name, path in MODULES.items()}
    # a package's __init__ importing its own submodules is not a circle through the submodule
    circles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for nxt in graph[node]:
            if nxt.startswith(node + "."):
                continue
            if state.get(nxt) == "open":
                circles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
    assert not circles, "import circles:\n" + "\n".join(circles)


def test_installed_packages_are_the_folders_and_claim_no_generic_name():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    folders = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "furuta_jax").rglob("__init__.py")}
    assert listed == folders | {"furuta_jax.tuning"}
    assert config["package-dir"] == {"furuta_jax.tuning": "tuning"}
    assert all(name == "furuta_jax" or name.startswith("furuta_jax.") for name in listed)


@pytest.mark.parametrize("old, new", [("furuta_jax.simulation", "furuta_jax.sim.simulation"),
                                      ("furuta_jax.params", "furuta_jax.model.params"),
                                      ("furuta_jax.presets", "furuta_jax.rig.presets")])
def test_old_module_paths_are_the_new_modules_with_a_warning(old, new):
    sys.modules.pop(old, None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)
    assert any(issubclass(w.category, DeprecationWarning) and new in str(w.message) for w in caught)


def test_tuning_is_part_of_the_package():
    import furuta_jax.tuning

    assert hasattr(furuta_jax.tuning, "TuneConfig")


def test_a_checkout_run_in_place_finds_its_tuning_folder_and_never_the_working_directorys(tmp_path):
    from furuta_jax._internal.checkout import CheckoutTuningFinder

    spec = CheckoutTuningFinder(ROOT / "furuta_jax").find_spec("furuta_jax.tuning")
    assert Path(spec.origin) == ROOT / "tuning" / "__init__.py"
    assert CheckoutTuningFinder(ROOT / "furuta_jax").find_spec("furuta_jax.other") is None
    (tmp_path / "tuning").mkdir()  # a folder named tuning elsewhere is not a checkout's
    assert CheckoutTuningFinder(tmp_path / "elsewhere" / "furuta_jax").find_spec("furuta_jax.tuning") is None

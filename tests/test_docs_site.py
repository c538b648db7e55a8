"""The documentation site: every public object has an API entry, the guide pages are their own
source (only BENCHMARKS.md and the tutorial script are included at build time), and (with the
``docs`` extra installed) ``mkdocs build --strict`` passes, broken links and anchors included."""

import importlib
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PUBLIC_MODULES = ("furuta_jax", "furuta_jax.maps", "furuta_jax.controllers.registry", "furuta_jax.output.interop", "furuta_jax.output.animation",
                  "furuta_jax.tuning")


def _hook():
    spec = importlib.util.spec_from_file_location("docs_include_hook", DOCS / "_hooks" / "include.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _resolve(identifier: str):
    if identifier.startswith("tuning."):  # the API page names the source folder, installed as furuta_jax.tuning
        identifier = "furuta_jax." + identifier
    parts = identifier.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for p in parts[i:]:
            obj = getattr(obj, p)
        return obj
    raise ImportError(identifier)


def test_every_public_object_has_an_api_reference_entry():
    directives = [m for page in sorted((DOCS / "api").glob("*.md"))
                  for m in re.findall(r"^::: ([\w.]+)$", page.read_text(), flags=re.M)]
    documented = [(ident, _resolve(ident)) for ident in directives]  # every directive names a real object
    missing = []
    for module_name in PUBLIC_MODULES:
        module = importlib.import_module(module_name)
        for name in module.__all__:
            obj = getattr(module, name)
            if not any(o is obj and ident.rsplit(".", 1)[-1] == name for ident, o in documented):
                missing.append(f"{module_name}.{name}")
    assert not missing, f"public objects without an API entry in docs/api/: {missing}"


def test_pages_include_only_whole_files_that_exist_and_never_the_readme():
    hook = _hook()
    markers = [(page, m["file"]) for page in DOCS.rglob("*.md") for m in hook._INCLUDE.finditer(page.read_text())]
    assert [name for _, name in markers] == ["BENCHMARKS.md"]
    assert all((ROOT / name).is_file() for _, name in markers)
    pages = "\n".join(page.read_text() for page in DOCS.rglob("*.md"))
    assert "include README" not in pages and "include-percent tutorial.py" in pages


def test_include_hook_rewrites_links_for_the_page():
    hook = _hook()
    text = "see [maps](docs/maps.md#scale), ![fig](docs/img/x.png), " \
           "[BENCHMARKS.md](BENCHMARKS.md), [web](https://example.org) and [here](#a)\n"
    out = hook.rewrite_links(text, "guide")
    assert "[maps](../maps.md#scale)" in out and "![fig](../img/x.png)" in out
    assert "`BENCHMARKS.md`" in out and "[web](https://example.org)" in out and "[here](#a)" in out


def test_percent_script_renders_text_cells_as_text_and_code_cells_as_code():
    hook = _hook()
    source = ("# ---\n# jupyter:\n#   kernelspec: {}\n# ---\n\n"
              "# %% [markdown]\n# # Title\n#\n# Some *text*.\n\n# %%\nx = 1\n\n# %%\n\n")
    md = hook.percent_to_markdown(source)
    assert md == "# Title\n\nSome *text*.\n\n```python\nx = 1\n```\n"


@pytest.mark.skipif(importlib.util.find_spec("jupytext") is None, reason="jupytext is not installed")
def test_tutorial_opens_as_a_notebook_with_its_text_and_code_cells():
    import jupytext

    nb = jupytext.read(DOCS / "tutorial.py")
    kinds = [c.cell_type for c in nb.cells]
    assert kinds.count("markdown") >= 7 and kinds.count("code") >= 7
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# Tutorial")
    assert any("fj.Controller" in c.source for c in nb.cells if c.cell_type == "code")
    assert "furuta_jax.output.animation" in nb.cells[-1].source  # animate is the last cell


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings") is None,
                    reason="the docs extra (mkdocs, mkdocs-material, mkdocstrings) is not installed")
def test_site_builds_strictly(tmp_path):
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)], cwd=ROOT,
                          capture_output=True, text=True, env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    api = (site / "api" / "simulation" / "index.html").read_text()
    assert "SimConfig" in api and "simulate_batch" in api
    tutorial = (site / "tutorial" / "index.html").read_text()
    assert "SaturatedLqr" in tutorial  # the tutorial script rendered as a page
    guide = (site / "guide" / "maps_summary" / "index.html").read_text()
    assert "../../img/map_phi1_phi2.png" in guide  # the page's image, relative to its folder
    bench = (site / "guide" / "benchmarks" / "index.html").read_text()
    assert 'id="history"' in bench  # BENCHMARKS.md rendered into the site


def test_rendered_sphinx_roles_become_optional_cross_references():
    hook = _hook()
    html = "see :class:<code>~furuta_jax.solvers.RK4</code> and :func:<code>furuta_jax.simulate</code>."
    out = hook.sphinx_roles_to_links(html)
    assert '<autoref identifier="furuta_jax.solvers.RK4" optional><code>RK4</code></autoref>' in out
    assert '<autoref identifier="furuta_jax.simulate" optional><code>furuta_jax.simulate</code></autoref>' in out
    assert ":class:" not in out and ":func:" not in out


@pytest.mark.skipif(importlib.util.find_spec("griffe") is None, reason="griffe (from the docs extra) is not installed")
def test_every_object_on_the_api_pages_has_a_docstring():
    import griffe

    loader = griffe.GriffeLoader(search_paths=[str(ROOT)])
    packages = {name: loader.load(name) for name in ("furuta_jax", "tuning")}
    loader.resolve_aliases(implicit=True, external=False)
    directives = [m for page in sorted((DOCS / "api").glob("*.md"))
                  for m in re.findall(r"^::: ([\w.]+)$", page.read_text(), flags=re.M)]
    undocumented = []
    for ident in directives:
        top, _, rest = ident.partition(".")
        obj = packages[top][rest] if rest else packages[top]
        if not obj.docstring or not obj.docstring.value.strip():
            undocumented.append(ident)
    assert not undocumented, f"objects on the API pages without a docstring: {undocumented}"

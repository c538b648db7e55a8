"""mkdocs hook: pages that render a file of the repository instead of copying it.

A page line of the form

- ``<!-- include BENCHMARKS.md -->`` is replaced by a whole Markdown file of the repository root
  (BENCHMARKS.md is written by ``python -m benchmarks.report``, so the page cannot drift from it);
- ``<!-- include-percent tutorial.py -->`` by a jupytext percent-format script of docs/, its
  ``# %% [markdown]`` cells as text and its ``# %%`` cells as Python code blocks.

Links in included root files are written relative to the repository root; they are rewritten to
be relative to the page (targets under docs/) or, for files outside the site, shown as code.
A missing file is an error, so ``mkdocs build --strict`` catches a renamed one.

The docstrings use Sphinx roles (``:class:`~furuta_jax.solvers.RK4```), which Markdown leaves as
``:class:<code>~furuta_jax.solvers.RK4</code>``; :func:`sphinx_roles_to_links` turns them into
cross-references to the API pages (plain code where the object has no page).
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"

_INCLUDE = re.compile(r"^<!-- include (?P<file>[\w./-]+) -->$", re.M)
_PERCENT = re.compile(r"^<!-- include-percent (?P<file>[\w./-]+) -->$", re.M)
_ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|obj|exc):<code>(?P<tilde>~?)(?P<target>[\w.]+)</code>")
_LINK = re.compile(r"(?P<bang>!?)\[(?P<text>[^\]]*)\]\((?P<target>[^)\s]+)\)")


def rewrite_links(text: str, page_dir: str) -> str:
    """Rewrite root-relative links of ``text`` for a page in ``docs/<page_dir>``.

    Targets under ``docs/`` become relative to the page; web links and in-page anchors are kept;
    any other repository file (outside the site) becomes its path as inline code.
    """

    def fix(m: re.Match) -> str:
        target = m["target"]
        if re.match(r"^[a-z]+:", target) or target.startswith("#"):
            return m[0]
        path, _, anchor = target.partition("#")
        if path.startswith("docs/"):
            rel = posixpath.relpath(path[len("docs/"):], page_dir or ".")
            return f"{m['bang']}[{m['text']}]({rel}{'#' + anchor if anchor else ''})"
        return f"`{path}`" if m["text"] in (path, f"`{path}`") else f"{m['text']} (`{path}`)"

    return _LINK.sub(fix, text)


def percent_to_markdown(source: str) -> str:
    """A jupytext percent-format script as Markdown: text cells as text, code cells as Python blocks
    (the ``# ---`` metadata header left out)."""
    lines = source.splitlines()
    if lines and lines[0] == "# ---":  # jupytext's YAML header (notebook metadata): not part of the page
        lines = lines[lines.index("# ---", 1) + 1:] if "# ---" in lines[1:] else lines
    cells: list[tuple[str, list[str]]] = []
    kind, body = "code", []
    for line in lines:
        if line.startswith("# %%"):
            cells.append((kind, body))
            kind, body = ("markdown" if "[markdown]" in line else "code"), []
        else:
            body.append(line)
    cells.append((kind, body))
    out = []
    for kind, body in cells:
        text = "\n".join(body).strip("\n")
        if not text.strip():
            continue
        if kind == "markdown":
            out.append("\n".join(re.sub(r"^# ?", "", line) for line in text.splitlines()))
        else:
            out.append(f"```python\n{text}\n```")
    return "\n\n".join(out) + "\n"


def expand(markdown: str, page_uri: str) -> str:
    """``markdown`` of the page ``page_uri`` (relative to docs/) with its include lines replaced."""
    page_dir = posixpath.dirname(page_uri)

    def include(m: re.Match) -> str:
        text = (ROOT / m["file"]).read_text(encoding="utf-8")
        return rewrite_links(text, page_dir)

    def percent(m: re.Match) -> str:
        return percent_to_markdown((DOCS / m["file"]).read_text(encoding="utf-8"))

    return _PERCENT.sub(percent, _INCLUDE.sub(include, markdown))


def sphinx_roles_to_links(html: str) -> str:
    """Replace rendered Sphinx roles by optional autorefs links (``~`` shows the last name only)."""

    def link(m: re.Match) -> str:
        target = m["target"]
        shown = target.rsplit(".", 1)[-1] if m["tilde"] else target
        return f'<autoref identifier="{target}" optional><code>{shown}</code></autoref>'

    return _ROLE.sub(link, html)


def on_page_markdown(markdown, page, config, files):  # mkdocs hook
    return expand(markdown, page.file.src_uri)


def on_page_content(html, page, config, files):  # mkdocs hook: before autorefs resolves links (on_env)
    return sphinx_roles_to_links(html)

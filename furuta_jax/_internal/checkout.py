"""``furuta_jax.tuning`` when the package runs from a source checkout that is not installed over.

Installed, the repository's top-level folder ``tuning/`` is ``furuta_jax/tuning`` (setuptools
``package-dir``; editable installs map it the same way). Run from a checkout without that mapping
(``python -m furuta_jax.cli`` in the repository root, say), the package's folder has no ``tuning/``:
this finder, consulted after the usual ones, serves the checkout's own ``tuning/`` beside it. It
never looks in the working directory.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from pathlib import Path

NAME = "furuta_jax.tuning"


class CheckoutTuningFinder(importlib.abc.MetaPathFinder):
    """Find ``furuta_jax.tuning`` in the checkout's ``tuning/`` folder, beside the package folder."""

    def __init__(self, package_dir: Path):
        self.folder = package_dir.parent / "tuning"

    def find_spec(self, fullname, path=None, target=None):
        if fullname != NAME or not (self.folder / "__init__.py").is_file():
            return None
        return importlib.util.spec_from_file_location(NAME, self.folder / "__init__.py",
                                                      submodule_search_locations=[str(self.folder)])


def install(package_dir: str | Path) -> None:
    """Append the finder to ``sys.meta_path`` (once), after the path and editable-install finders."""
    if not any(isinstance(f, CheckoutTuningFinder) for f in sys.meta_path):
        sys.meta_path.append(CheckoutTuningFinder(Path(package_dir)))

"""The installed package's version (read, never defined here: pyproject.toml is the source)."""

from __future__ import annotations

__all__ = ["package_version"]


def package_version() -> str:
    """The installed furuta-jax version (``importlib.metadata``), or ``"0+unknown"`` (a source tree not installed)."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("furuta-jax")
    except PackageNotFoundError:
        return "0+unknown"
    except Exception:  # a broken installation must not stop the tool
        return "0+unknown"

"""The installed package's version (read, never defined here: pyproject.toml is the source)."""

from __future__ import annotations

__all__ = ["package_version"]


def package_version() -> str:
    """``importlib.metadata`` version of ``furuta-jax``; else ``furuta_jax.__version__``; else ``"0+unknown"``."""
    from importlib import metadata

    try:
        return metadata.version("furuta-jax")
    except metadata.PackageNotFoundError:  # running from a source tree that is not installed
        pass
    import furuta_jax

    return str(getattr(furuta_jax, "__version__", None) or "0+unknown")

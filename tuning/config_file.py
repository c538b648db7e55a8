"""Reading tuning settings from a file (``--config FILE``): JSON or TOML, checked to be an object/table."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from furuta_jax.output.io import read_json

__all__ = ["load_config"]


def _load_toml(path):
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ValueError(f"--config: file not found: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"--config: not valid TOML ({path}: {e})") from None
    except OSError as e:
        raise ValueError(f"--config: cannot read {path}: {e.strerror}") from None


def load_config(path) -> dict[str, Any]:
    """Settings from a JSON (``.json``) or TOML (``.toml``, anything else tried as JSON) file."""
    text_path = str(path)
    data = _load_toml(path) if text_path.endswith(".toml") else read_json(path, "--config")
    if not isinstance(data, Mapping):
        raise ValueError(f"--config: {path} must hold an object/table of settings")
    return dict(data)

"""Reading a TOML file (configs and presets) with the project's error for bad input."""

from __future__ import annotations

import tomllib
from pathlib import Path

from spcoa_jax.errors import SpcoaError


def read_toml(path: str | Path, what: str = "file") -> dict:
    """The table of the TOML file ``path``; a missing or malformed file raises
    :class:`SpcoaError` naming it (``what`` says what it was meant to be: "config", "preset")."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as err:
        raise SpcoaError(f"cannot read the {what} ({err.strerror})", path=path) from err
    except tomllib.TOMLDecodeError as err:
        raise SpcoaError(f"expected TOML ({err})", path=path) from err

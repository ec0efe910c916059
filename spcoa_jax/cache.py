"""The persistent JAX compilation cache: compiled XLA programs kept on disk, so that the next
process running the same programs (a second ``spcoa`` command, the next test run) loads them
instead of compiling them again.

``spcoa`` turns it on before it runs a command (``spcoa --no-cache COMMAND`` or
``SPCOA_CACHE=off`` leaves it off); a library user calls :func:`enable_compilation_cache` once,
before the first compile. JAX keys an entry by the program, its compile options and devices, the
jax/jaxlib version and ``XLA_FLAGS``, so a changed program or an upgrade compiles afresh instead
of loading a stale entry. Nothing is ever evicted: delete the folder to reclaim its space.

The folder is ``$SPCOA_CACHE``, else ``$XDG_CACHE_HOME/spcoa-jax/jax`` (by default
``~/.cache/spcoa-jax/jax``). Like any compilation cache it is trusted code: do not point it at a
folder that others may write to.

This module imports jax only when it turns the cache on (``spcoa --help`` stays light).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

CACHE_ENV = "SPCOA_CACHE"
"""The environment variable naming the cache folder, or ``off``."""

OFF = "off"


def cache_folder() -> Path | None:
    """The cache folder the environment asks for: ``$SPCOA_CACHE`` (None where it is ``off``),
    else ``$XDG_CACHE_HOME/spcoa-jax/jax``, else ``~/.cache/spcoa-jax/jax``."""
    env = os.environ.get(CACHE_ENV, "").strip()
    if env.lower() == OFF:
        return None
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"  # XDG: absolute only
    return base / "spcoa-jax" / "jax"


def enable_compilation_cache(folder: str | os.PathLike | None = None) -> Path | None:
    """Turn JAX's persistent compilation cache on, in ``folder`` (default: :func:`cache_folder`),
    for every program however small or fast to compile (JAX's own defaults skip programs that
    compile in under a second, which are most of this project's). Returns the folder, or None
    where the cache stays off: ``SPCOA_CACHE=off`` without a ``folder``, or a folder that cannot
    be created (a warning says so; the command then runs, compiling as usual).

    Call it before the first compile. Called again with another folder, it moves the cache there
    for the programs compiled from then on."""
    path = cache_folder() if folder is None else Path(folder).expanduser()
    if path is None:
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        warnings.warn(f"no JAX compilation cache: cannot create {path} ({err}); set "
                      f"{CACHE_ENV} to a writable folder, or to {OFF!r}", stacklevel=2)
        return None

    import jax
    from jax.experimental.compilation_cache import compilation_cache

    previous = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(path))
    # cache every program: the many small ones too (JAX's default skips compiles under 1 s) ...
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    # ... and entries of any size (-1: no minimum, and JAX does not override it)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    if previous is not None and previous != str(path):
        compilation_cache.reset_cache()  # JAX opens its cache once: reopen it in the new folder
    return path

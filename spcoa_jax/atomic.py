"""Whole files or nothing: every result, map and Θ the project writes goes through here, so a
reader (or a resumed run) never sees a half-written file."""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from pathlib import Path

import numpy as np


def write_atomic(path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, flush it to disk, then rename it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        # an interrupt can land just after the rename: the file is whole and tmp is gone, and
        # the interrupt, not a missing tmp, is what the caller must see
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def save_npz_atomic(file, /, **arrays) -> None:
    """``np.savez`` of ``arrays`` (any names, ``path`` too) to ``file``, its folder made, atomically."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    Path(file).parent.mkdir(parents=True, exist_ok=True)
    write_atomic(file, buf.getvalue())

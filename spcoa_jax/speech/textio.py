"""Reading and writing recognizer text files whose encoding (UTF-8 or Shift-JIS) may not be
stated (decoding is :func:`spcoa_jax.world.tables.read_text`'s)."""

from __future__ import annotations

from spcoa_jax.atomic import write_atomic
from spcoa_jax.world.tables import read_text


def read_lines(path, encoding: str | None = None) -> list[str]:
    """The file's lines, decoded with ``encoding`` or else UTF-8 or Shift-JIS."""
    return read_text(path, encoding).splitlines()


def write_text_atomic(path, text: str, encoding: str = "utf-8") -> None:
    """Write a whole file or nothing: a reader never sees it half-written."""
    write_atomic(path, text.encode(encoding))

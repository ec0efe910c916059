"""Reading recognizer text files whose encoding (UTF-8 or Shift-JIS) may not be stated."""

from __future__ import annotations

import os

from spcoa_jax.errors import SpcoaError

ENCODINGS = ("utf-8-sig", "cp932")
"""Tried in order when no encoding is given; cp932 is Windows Shift-JIS, as Julius writes it."""


def read_lines(path, encoding: str | None = None) -> list[str]:
    """The file's lines, decoded with ``encoding`` or the first of ``ENCODINGS`` that fits."""
    data = open(path, "rb").read()
    for enc in ([encoding] if encoding else ENCODINGS):
        try:
            return data.decode(enc).splitlines()
        except UnicodeDecodeError as err:
            failure = (enc, err)
        except LookupError:
            raise SpcoaError(f"unknown text encoding {encoding!r}", path=path) from None
    enc, err = failure
    line = data[:err.start].count(b"\n") + 1
    tried = encoding or " or ".join(ENCODINGS)
    raise SpcoaError(f"text is not valid {tried} (byte {err.start} does not decode as {enc})",
                     path=path, line=line)


def write_text_atomic(path, text: str, encoding: str = "utf-8") -> None:
    """Write a whole file or nothing: a reader never sees it half-written."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding=encoding) as f:
        f.write(text)
    os.replace(tmp, path)

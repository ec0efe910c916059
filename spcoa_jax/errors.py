"""The one exception type the project raises for bad input."""

from __future__ import annotations

import os


class SpcoaError(ValueError):
    """Bad input: a malformed map, lattice, config, stream or dataset.

    The message always names where (file, and line or key when known) and what was expected.
    """

    def __init__(self, message: str, *, path: str | os.PathLike | None = None,
                 line: int | None = None, key: str | None = None):
        where = []
        if path is not None:
            where.append(str(path))
        if line is not None:
            where.append(f"line {line}")
        if key is not None:
            where.append(f"key '{key}'")
        self.path, self.line, self.key, self.message = path, line, key, message
        super().__init__(f"{': '.join(where)}: {message}" if where else message)

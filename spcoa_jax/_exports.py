"""Public names imported on first use (PEP 562): a package's ``__init__`` lists where each of
its names lives, and importing the package (or a light module inside it) costs nothing more."""

from __future__ import annotations

import importlib
import types


def exports(package: str, homes: dict[str, list[str]]):
    """(``__all__``, ``__getattr__``, ``__dir__``) for ``package`` whose public names live in
    the modules ``homes`` maps to them."""
    home = {name: module for module, names in homes.items() for name in names}
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str):
        if name not in home:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(home[name]), name)
        if isinstance(value, types.ModuleType):
            # a subpackage's function named like its module (localize.mcl.mcl): once that module
            # is imported, the import system binds the name in the subpackage to the module
            value = getattr(value, name)
        namespace[name] = value  # later lookups skip this function
        return value

    names = sorted(home)
    return names, __getattr__, lambda: names

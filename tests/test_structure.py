"""The package's shape: dependencies flow one way (DESIGN.md's layout).

Every import counts, function-local ones included: ``cli`` is imported by nothing else, no two
subpackages of ``spcoa_jax`` import each other, and ``kernels`` imports nothing of the project.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at any depth of its code."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names}
    return found


def _part(module: str) -> str | None:
    """The part of the project a module belongs to: ``kernels``, a subpackage or a top-level
    module of ``spcoa_jax`` (``spcoa_jax.robot``, ``spcoa_jax.metrics``), or ``spcoa_jax`` for
    the package's ``__init__`` (which names the public API of every part)."""
    parts = module.split(".")
    if parts[0] == "kernels":
        return "kernels"
    if parts[0] != "spcoa_jax":
        return None
    if len(parts) > 1 and parts[1] != "__init__" and (
            (ROOT / "spcoa_jax" / parts[1]).is_dir()
            or (ROOT / "spcoa_jax" / f"{parts[1]}.py").is_file()):
        return f"spcoa_jax.{parts[1]}"
    return "spcoa_jax"


def _graph() -> dict[str, set[str]]:
    """part → the other parts its modules import."""
    edges: dict[str, set[str]] = defaultdict(set)
    for path in list((ROOT / "spcoa_jax").rglob("*.py")) + list((ROOT / "kernels").rglob("*.py")):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        src = _part(module)
        for imported in _imports(path):
            dst = _part(imported)
            if dst is not None and dst != src:
                edges[src].add(dst)
    return edges


def test_only_cli_imports_cli():
    offenders = {src for src, dsts in _graph().items() if "spcoa_jax.cli" in dsts}
    # ``python -m spcoa_jax`` is the command itself
    assert offenders == {"spcoa_jax.__main__"}, f"outside spcoa_jax/cli/, {offenders} import it"


def test_no_two_parts_import_each_other():
    edges = _graph()
    cycles = sorted({tuple(sorted((a, b))) for a, dsts in edges.items() for b in dsts
                     if a in edges.get(b, set()) and a != "spcoa_jax" and b != "spcoa_jax"})
    assert not cycles, f"subpackages that import each other: {cycles}"


def test_kernels_know_nothing_of_the_project():
    assert not (_graph().get("kernels", set()) - {"kernels"})


def test_every_public_name_resolves():
    import importlib

    import spcoa_jax

    for package in ["spcoa_jax", "spcoa_jax.robot", "spcoa_jax.world", "spcoa_jax.localize",
                    "spcoa_jax.speech", "spcoa_jax.concepts", "spcoa_jax.experiments",
                    "spcoa_jax.metrics", "spcoa_jax.navigate"]:
        module = importlib.import_module(package)
        missing = [n for n in module.__all__ if not hasattr(module, n)]
        assert not missing, f"{package}.__all__ names what it lacks: {missing}"
    assert spcoa_jax.fit is importlib.import_module("spcoa_jax.concepts.fit").fit


def test_help_imports_no_heavy_dependency():
    import subprocess
    import sys

    code = ("import sys; from spcoa_jax.cli import main\n"
            "try: main(['--help'])\nexcept SystemExit: pass\n"
            "print(sorted(m for m in ('jax', 'numpy', 'matplotlib', 'scipy') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"


def test_a_public_function_named_like_its_module_stays_the_function():
    # once spcoa_jax.localize.mcl (the module) is imported, the import system binds "mcl" in
    # the subpackage to the module; the top-level name must still be the function
    code = ("import spcoa_jax.localize.mcl, spcoa_jax.speech.segment, spcoa_jax as sp; "
            "import spcoa_jax.navigate.viterbi; "
            "assert callable(sp.mcl) and callable(sp.segment) and callable(sp.fit) "
            "and callable(sp.viterbi)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0

"""The layering, read from the source: the core (`owmm_logs`) imports nothing above it,
and the consumers (`replayers`) never import the sources (`recorders`).

Every module is parsed with `ast`; imports count at any depth (inside functions, under
`TYPE_CHECKING`, in `try`), and so do dynamic ones: `importlib.import_module("…")` and
`__import__("…")` with a literal name.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
TOP_LEVEL = ("owmm_logs", "owmm_cli", "recorders", "replayers")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve_relative(module: str | None, level: int, importer: str, is_package: bool) -> str:
    base = importer.split(".")
    if not is_package:
        base.pop()
    base = base[:len(base) - (level - 1)] if level > 1 else base
    return ".".join(base + ([module] if module else []))


def _dynamic_target(node: ast.Call) -> str | None:
    """The literal module name of `importlib.import_module("x")`, `import_module("x")` or
    `__import__("x")`; None for any other call."""
    fn = node.func
    name = fn.attr if isinstance(fn, ast.Attribute) else fn.id if isinstance(fn, ast.Name) else None
    if name not in ("import_module", "__import__") or not node.args:
        return None
    first = node.args[0]
    if isinstance(first, ast.Constant) and isinstance(first.value, str):
        return first.value
    return None


def imported_modules(source: str, importer: str, is_package: bool = False) -> Iterator[str]:
    """Every module name `source` imports, at any depth, dynamic literal ones included."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                yield _resolve_relative(node.module, node.level, importer, is_package)
            elif node.module:
                yield node.module
        elif isinstance(node, ast.Call):
            target = _dynamic_target(node)
            if target is not None:
                yield target


def imports_of_package(package: str) -> dict[str, set[str]]:
    """module → the top-level packages of ours it imports, for every module of `package`."""
    out: dict[str, set[str]] = {}
    for path in sorted((REPO / package).rglob("*.py")):
        name = _module_name(path)
        tops = {m.split(".")[0] for m in imported_modules(path.read_text(encoding="utf-8"), name,
                                                            path.name == "__init__.py")}
        out[name] = tops & set(TOP_LEVEL)
    return out


def test_the_scanner_sees_nested_relative_and_dynamic_imports() -> None:
    source = (
        "import os\n"
        "def f():\n"
        "    from recorders.pybullet_fetch import sim\n"
        "    import importlib\n"
        "    importlib.import_module('replayers.view')\n"
        "    return __import__('owmm_cli.main')\n"
        "if False:\n"
        "    from . import sibling\n"
        "    from ..vlm import oracle\n"
    )
    found = set(imported_modules(source, "owmm_logs.agent.prompt"))
    assert {"os", "recorders.pybullet_fetch", "importlib", "replayers.view", "owmm_cli.main",
            "owmm_logs.agent", "owmm_logs.vlm"} <= found


@pytest.mark.parametrize("package,forbidden", [
    ("owmm_logs", {"recorders", "replayers", "owmm_cli"}),
    ("replayers", {"recorders", "owmm_cli"}),
    ("recorders", {"replayers", "owmm_cli"}),
])
def test_no_package_imports_a_layer_above_it(package: str, forbidden: set[str]) -> None:
    graph = imports_of_package(package)
    assert len(graph) > 5, f"no modules found under {package}/"
    offenders = {module: sorted(tops & forbidden) for module, tops in graph.items() if tops & forbidden}
    assert offenders == {}


def test_the_command_line_is_the_package_that_joins_them() -> None:
    graph = imports_of_package("owmm_cli")
    used = set().union(*graph.values())
    assert {"owmm_logs", "recorders", "replayers"} <= used

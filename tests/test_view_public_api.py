"""The project talks to rerun-sdk through its public API only: no module imports the native
`rerun_bindings` layer or an underscore name of rerun (a private module, class or function),
so a rerun-sdk release that keeps its public API keeps `owmm view` working."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("owmm_logs", "owmm_cli", "recorders", "replayers", "bench", "tests")
RERUN_MODULES = ("rerun", "rerun_bindings", "rerun_sdk", "rerun_cli")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _rerun(module: str) -> bool:
    return module.split(".")[0] in RERUN_MODULES


def violations(source: str) -> list[str]:
    """What in `source` reaches past rerun's public API, one line each."""
    tree = ast.parse(source)
    bound: set[str] = set()          # local names of rerun modules and objects
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if not _rerun(alias.name):
                    continue
                if alias.name.split(".")[0] == "rerun_bindings" or any(_private(p) for p in alias.name.split(".")):
                    out.append(f"line {node.lineno}: import {alias.name}")
                bound.add(alias.asname or alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and _rerun(node.module):
            parts = node.module.split(".")
            if parts[0] == "rerun_bindings" or any(_private(p) for p in parts):
                out.append(f"line {node.lineno}: from {node.module} import ...")
            for alias in node.names:
                if _private(alias.name):
                    out.append(f"line {node.lineno}: from {node.module} import {alias.name}")
                bound.add(alias.asname or alias.name)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("rerun_bindings"):
            out.append(f"line {node.lineno}: names {node.value!r}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            base = node.value
            while isinstance(base, (ast.Attribute, ast.Call, ast.Subscript)):
                base = base.func if isinstance(base, ast.Call) else base.value
            if isinstance(base, ast.Name) and base.id in bound:
                out.append(f"line {node.lineno}: {base.id}…{node.attr}")
    return out


def _sources() -> list[Path]:
    """Every module of the project (this one names the private names it looks for)."""
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py") if p != Path(__file__).resolve())


@pytest.mark.parametrize("snippet", [
    "import rerun_bindings",
    "from rerun_bindings import ChunkInternal",
    "import rerun_bindings as b",
    "from rerun.urdf import _UrdfTreeInternal",
    "from rerun._baseclasses import ComponentColumn",
    "import rerun as rr\nrr.components.BlobBatch._ARROW_DATATYPE",
    "import rerun.blueprint as rrb\nrrb.Blueprint(1)._log_to_stream(None)",
    "from rerun import chunk\nchunk.Chunk._internal",
    "import importlib\nimportlib.import_module('rerun_bindings')",
])
def test_the_check_catches(snippet: str) -> None:
    assert violations(snippet), snippet


def test_the_check_allows_the_public_api() -> None:
    assert violations("import rerun as rr\nimport rerun.blueprint as rrb\nfrom rerun.urdf import UrdfTree\n"
                      "from rerun.chunk import RrdReader\nrr.send_columns('/a', [], [])\nrr.__version__\n"
                      "x = object()\nx._private = 1\n") == []


def test_no_module_reaches_past_reruns_public_api() -> None:
    sources = _sources()
    assert any(p.parts[-3:] == ("replayers", "view", "recording.py") for p in sources)
    found = {str(p.relative_to(ROOT)): v for p in sources if (v := violations(p.read_text(encoding="utf-8")))}
    assert found == {}

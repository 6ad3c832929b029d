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


def _private_name(dotted: str) -> bool:
    """A dotted rerun name that is not public: `rerun_bindings…` or one with an underscore part."""
    parts = dotted.split(".")
    return parts[0] == "rerun_bindings" or any(_private(p) for p in parts)


def _root(node: ast.AST) -> ast.AST:
    """The name an attribute chain, call or subscript starts from (`rr` of `rr.a.b()[0].c`)."""
    while isinstance(node, (ast.Attribute, ast.Call, ast.Subscript)):
        node = node.func if isinstance(node, ast.Call) else node.value
    return node


def _bound_names(tree: ast.AST) -> set[str]:
    """Local names of rerun modules and of what comes from them: imports, then (until
    nothing changes) names assigned from a bound name (``Recording = rr.RecordingStream``,
    ``rec = rr.RecordingStream(...)``) and parameters annotated with one (``rec: Recording``),
    so that ``rec._x`` is caught as well as ``rr._x``."""
    bound: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            bound |= {a.asname or a.name.split(".")[0] for a in node.names if _rerun(a.name)}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and _rerun(node.module):
            bound |= {a.asname or a.name for a in node.names}

    def from_rerun(expr: ast.AST | None) -> bool:
        if expr is None:
            return False
        if isinstance(expr, ast.BinOp):          # `rr.X | None`
            return from_rerun(expr.left) or from_rerun(expr.right)
        root = _root(expr)
        return isinstance(root, ast.Name) and root.id in bound

    while True:
        before = len(bound)
        for node in ast.walk(tree):
            if isinstance(node, (ast.Assign, ast.AnnAssign)) and from_rerun(node.value):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                bound |= {t.id for t in targets if isinstance(t, ast.Name)}
            elif isinstance(node, ast.AnnAssign) and from_rerun(node.annotation) and isinstance(node.target, ast.Name):
                bound.add(node.target.id)
            elif isinstance(node, ast.arg) and from_rerun(node.annotation):
                bound.add(node.arg)
            elif isinstance(node, (ast.With, ast.AsyncWith)):
                bound |= {i.optional_vars.id for i in node.items
                          if isinstance(i.optional_vars, ast.Name) and from_rerun(i.context_expr)}
        if len(bound) == before:
            return bound


def violations(source: str) -> list[str]:
    """What in `source` reaches past rerun's public API, one line each."""
    tree = ast.parse(source)
    bound = _bound_names(tree)
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _rerun(alias.name) and _private_name(alias.name):
                    out.append(f"line {node.lineno}: import {alias.name}")
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and _rerun(node.module):
            if _private_name(node.module):
                out.append(f"line {node.lineno}: from {node.module} import ...")
            for alias in node.names:
                if _private(alias.name):
                    out.append(f"line {node.lineno}: from {node.module} import {alias.name}")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            # a module named in a string (importlib.import_module, __import__, find_spec…)
            name = node.value
            if name.replace(".", "").replace("_", "").isalnum() and _rerun(name) and _private_name(name):
                out.append(f"line {node.lineno}: names {name!r}")
        elif isinstance(node, ast.Attribute) and _private(node.attr):
            base = _root(node.value)
            if isinstance(base, ast.Name) and base.id in bound:
                out.append(f"line {node.lineno}: {base.id}…{node.attr}")
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in ("getattr", "setattr", "hasattr", "delattr") and len(node.args) >= 2
              and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str)
              and _private(node.args[1].value)):
            base = _root(node.args[0])
            if isinstance(base, ast.Name) and base.id in bound:
                out.append(f"line {node.lineno}: {node.func.id}({base.id}…, {node.args[1].value!r})")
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
    "import importlib\nimportlib.import_module('rerun._baseclasses')",
    "__import__('rerun.blueprint._base')",
    "import rerun\nrerun.blueprint.api._x",
    "import rerun as rr\ngetattr(rr.components, '_ARROW_DATATYPE')",
    "import rerun as rr\nrec = rr.RecordingStream('a')\nrec._inner",
    "import rerun as rr\nRecording = rr.RecordingStream\ndef f(rec: Recording) -> None:\n    rec._inner",
    "import rerun as rr\ndef f(rec: rr.RecordingStream | None) -> None:\n    rec._inner",
    "from rerun.chunk import RrdReader\nwith RrdReader('a') as r:\n    r._x",
])
def test_the_check_catches(snippet: str) -> None:
    assert violations(snippet), snippet


def test_the_check_allows_the_public_api() -> None:
    assert violations("import rerun as rr\nimport rerun.blueprint as rrb\nfrom rerun.urdf import UrdfTree\n"
                      "from rerun.chunk import RrdReader\nrr.send_columns('/a', [], [])\nrr.__version__\n"
                      "x = object()\nx._private = 1\nrec = make()\nrec._private\n"
                      "import importlib\nimportlib.util.find_spec('rerun_cli')\ngetattr(x, '_y')\n"
                      "msg = '_not a module'\n") == []


def test_no_module_reaches_past_reruns_public_api() -> None:
    sources = _sources()
    assert any(p.parts[-3:] == ("replayers", "view", "recording.py") for p in sources)
    found = {str(p.relative_to(ROOT)): v for p in sources if (v := violations(p.read_text(encoding="utf-8")))}
    assert found == {}

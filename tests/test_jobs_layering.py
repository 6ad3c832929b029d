"""Only the command line draws: the library packages report progress as events
(`owmm_logs/jobs.py`) and never import rich's progress display."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LIBRARY = ("owmm_logs", "recorders", "replayers")


def _progress_imports(path: Path) -> list[int]:
    """The lines of `path` that import rich.progress (at any depth, in any form)."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import) and any(a.name == "rich.progress" or a.name.startswith("rich.progress.")
                                                for a in node.names):
            lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module is not None and (
                node.module.startswith("rich.progress")
                or (node.module == "rich" and any(a.name == "progress" for a in node.names))):
            lines.append(node.lineno)
    return lines


def test_no_library_module_imports_rich_progress() -> None:
    found = [f"{p.relative_to(REPO)}:{line}" for package in LIBRARY for p in sorted((REPO / package).rglob("*.py"))
             for line in _progress_imports(p)]
    assert found == []


def test_the_scan_sees_every_form_of_the_import(tmp_path: Path) -> None:
    forms = ["import rich.progress", "from rich.progress import Progress", "from rich import progress",
             "def f():\n    from rich.progress import BarColumn"]
    for i, form in enumerate(forms):
        (tmp_path / f"m{i}.py").write_text(form + "\n")
    assert [bool(_progress_imports(tmp_path / f"m{i}.py")) for i in range(len(forms))] == [True] * len(forms)
    (tmp_path / "ok.py").write_text("from rich.table import Table\nimport rich.console\n")
    assert _progress_imports(tmp_path / "ok.py") == []


_RUNS = r"""
import sys
import owmm_logs.jobs, recorders.engines, recorders.record, recorders.rosbag.convert
import replayers.replay.runner, replayers.sft.logs_to_dataset
print("rich.progress" in sys.modules, "rich.console" in sys.modules)
"""


def test_importing_the_record_replay_export_and_convert_code_loads_no_bar() -> None:
    p = subprocess.run([sys.executable, "-c", _RUNS], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split()[-2:] == ["False", "False"]

"""The package's public face: `owmm_logs.__all__` resolves, lists itself, and costs nothing.

`import owmm_logs` is paid by every command, every worker process and every
`from owmm_logs.x import y`: its names load with their module on first use (PEP 562).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import subprocess
import sys
from pathlib import Path

import pytest

import owmm_logs

REPO_ROOT = Path(__file__).resolve().parent.parent


def _fresh_python(code: str) -> object:
    """What `code` prints as JSON, run in a new interpreter (nothing imported yet)."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=REPO_ROOT, timeout=120)
    return json.loads(out.stdout)


def _home_module(name: str) -> str:
    return f"owmm_logs.{owmm_logs._HOME[name]}"


def test_all_has_no_duplicates_and_each_name_has_a_home() -> None:
    assert len(owmm_logs.__all__) == len(set(owmm_logs.__all__))
    assert sorted(owmm_logs.__all__) == sorted(owmm_logs._HOME)


@pytest.mark.parametrize("name", owmm_logs.__all__)
def test_every_public_name_is_its_home_modules_object(name: str) -> None:
    home = importlib.import_module(_home_module(name))
    assert getattr(owmm_logs, name) is getattr(home, name)


def test_dir_lists_every_public_name_before_any_is_loaded() -> None:
    listed = _fresh_python("import json, owmm_logs; print(json.dumps(dir(owmm_logs)))")
    assert isinstance(listed, list)
    assert set(owmm_logs.__all__) <= set(listed)
    assert "__version__" in listed


def test_star_import_gives_exactly_all() -> None:
    namespace: dict[str, object] = {}
    exec("from owmm_logs import *", namespace)
    assert set(namespace) - {"__builtins__"} == set(owmm_logs.__all__)


def test_an_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no_such_name"):
        owmm_logs.no_such_name  # noqa: B018 - the attribute access is the test
    # A submodule that is not a public name still imports as a submodule.
    from owmm_logs import digest
    assert digest.__name__ == "owmm_logs.digest"


def test_importing_the_package_loads_no_other_module() -> None:
    loaded = _fresh_python(
        "import json, sys; before = set(sys.modules); import owmm_logs; "
        "print(json.dumps(sorted(set(sys.modules) - before)))")
    assert loaded == ["owmm_logs"]


def test_a_name_loads_only_what_its_module_needs() -> None:
    # The errors are plain classes: catching one must not load numpy or mcap.
    loaded = _fresh_python(
        "import json, sys; from owmm_logs import OwmmError, LogError; "
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'mcap'))))")
    assert loaded == []


def test_version_is_the_distributions() -> None:
    assert owmm_logs.__version__ == importlib.metadata.version("owmm-logs")

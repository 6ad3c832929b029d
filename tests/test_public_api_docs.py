"""The documentation site's pages hold: docs/library.md's snippets run, and the API pages
(docs/api/*.md) name objects that exist and cover every public name.

`make docs` renders the site (mkdocs.yml, warnings as errors); these tests keep the pages'
content true without mkdocs installed.
"""

from __future__ import annotations

import importlib
import re
import types
from pathlib import Path
from typing import Any

import pytest
from ruamel.yaml import YAML

import owmm_logs
from owmm_logs import Action, EpisodeReader, Target

REPO_ROOT = Path(__file__).resolve().parent.parent
DOCS = REPO_ROOT / "docs"
_PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```$", re.DOTALL | re.MULTILINE)
# `::: dotted.path` and the indented YAML of its options beneath it.
_DIRECTIVE = re.compile(r"^::: *(\S+)\n((?:(?:    .*)?\n)*)", re.MULTILINE)


def python_blocks(page: Path) -> list[str]:
    return _PYTHON_BLOCK.findall(page.read_text(encoding="utf-8"))


def directives(page: Path) -> list[tuple[str, dict[str, Any]]]:
    """Each mkdocstrings directive of `page`: the object's path and its options."""
    out = []
    for path, block in _DIRECTIVE.findall(page.read_text(encoding="utf-8")):
        config = YAML(typ="safe").load(block) if block.strip() else None
        out.append((path, dict((config or {}).get("options") or {})))
    return out


def resolve(path: str) -> object:
    """The object a dotted path names: a module, or an attribute of the longest module prefix."""
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(path)


@pytest.fixture(scope="module")
def library_namespace(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """docs/library.md's python blocks, run in order in one namespace as a reader would,
    from a folder that has the repository's sample_logs/ and an empty out/."""
    cwd = tmp_path_factory.mktemp("library")
    (cwd / "sample_logs").symlink_to(REPO_ROOT / "sample_logs", target_is_directory=True)
    namespace: dict[str, Any] = {"__name__": "library_md"}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(cwd)
        for i, block in enumerate(python_blocks(DOCS / "library.md")):
            exec(compile(block, f"docs/library.md, python block {i + 1}", "exec"), namespace)
    namespace["__cwd__"] = cwd
    return namespace


def test_the_library_page_has_its_sections_as_code() -> None:
    headings = re.findall(r"^## (.+)$", (DOCS / "library.md").read_text(encoding="utf-8"), re.MULTILINE)
    assert headings[:5] == ["Read an episode", "Iterate its steps", "Write one",
                            "Parse a model answer into an action", "Handle errors"]
    assert len(python_blocks(DOCS / "library.md")) >= 5


def test_the_library_snippets_run_and_do_what_the_page_says(library_namespace: dict[str, Any]) -> None:
    written = library_namespace["__cwd__"] / "out" / "hello.mcap"
    with EpisodeReader(written) as log:
        assert len(log) == 1
        assert log.episode.episode_id == library_namespace["info"].episode_id
        assert log.result is not None and log.result["outcome"] == "success"
    action, bad, target = (library_namespace[k] for k in ("action", "bad", "target"))
    assert isinstance(action, Action) and action.valid and action.kind == "pick"
    assert isinstance(bad, Action) and not bad.valid and bad.error
    assert isinstance(target, Target) and target.valid


def test_the_library_snippets_use_only_the_public_names() -> None:
    imported: set[str] = set()
    for block in python_blocks(DOCS / "library.md"):
        for names in re.findall(r"^from owmm_logs import (.+)$", block, re.MULTILINE):
            imported.update(n.strip() for n in names.split(","))
        assert not re.search(r"^from owmm_logs\.", block, re.MULTILINE), "import from the package"
    assert imported and imported <= set(owmm_logs.__all__)


API_PAGES = sorted((DOCS / "api").glob("*.md"))


@pytest.mark.parametrize("page", API_PAGES, ids=lambda p: p.name)
def test_every_api_directive_names_an_existing_object(page: Path) -> None:
    found = directives(page)
    assert found, f"{page.name} documents nothing"
    for path, options in found:
        obj = resolve(path)
        for member in options.get("members") or ():
            assert hasattr(obj, member), f"{page.name}: {path} has no {member}"


def _documented() -> set[tuple[str, str]]:
    """(module, name) pairs the API pages render: a whole module, listed members, or one object."""
    out: set[tuple[str, str]] = set()
    for page in API_PAGES:
        for path, options in directives(page):
            obj = resolve(path)
            members = options.get("members", True)
            if isinstance(obj, types.ModuleType):
                names = vars(obj) if members is True else members or ()
                out.update((path, n) for n in names)
            else:
                module, _, name = path.rpartition(".")
                out.add((module, name))
    return out


def test_the_api_pages_cover_every_public_name() -> None:
    documented = _documented()
    missing = [n for n in owmm_logs.__all__ if (f"owmm_logs.{owmm_logs._HOME[n]}", n) not in documented]
    assert missing == []


def test_the_site_nav_names_every_page_and_only_existing_ones() -> None:
    config = (REPO_ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    in_nav = set(re.findall(r":\s*(\S+\.md)\s*$", config, re.MULTILINE))
    on_disk = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert in_nav == on_disk

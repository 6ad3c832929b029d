"""Shared fixtures: seeded synthetic logs, written once per session."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session", autouse=True)
def asset_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The scenes' generated textures and meshes go to a folder of the test session (and the
    subprocesses it starts), not the user's cache: every run generates them afresh."""
    folder = tmp_path_factory.mktemp("owmm-cache")
    os.environ["OWMM_CACHE_DIR"] = str(folder)
    return folder


@pytest.fixture(scope="session")
def synthetic_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    path = tmp_path_factory.mktemp("logs") / "synthetic.mcap"
    return write_synthetic_episode(path, SyntheticSpec(episode_id="synth-7", seed=7, steps=8, width=128, height=128))


@pytest.fixture(scope="session")
def torch() -> ModuleType:
    """torch, or the test skips. A fixture, not a module-level importorskip: torch and
    transformers take seconds to import, paid only when a test that needs them runs."""
    return pytest.importorskip("torch")


@pytest.fixture(scope="session")
def transformers(torch: ModuleType) -> ModuleType:
    """transformers (with torch and PIL), or the test skips."""
    pytest.importorskip("PIL")
    return pytest.importorskip("transformers")


@pytest.fixture(scope="session")
def expert_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of oracle-driven simulated episodes (160×160; tests/export_support.py lists
    them), recorded once per test session. Read it; never write into it."""
    from tests.export_support import record_expert_logs
    return record_expert_logs(tmp_path_factory.mktemp("expert_logs"))


@pytest.fixture(scope="session")
def synthetic_logs(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """`synthetic_logs(n=3, steps=8, size=96)`: a folder of `n` seeded synthetic episodes
    (`tests/replay_support.py::make_logs`), written once per test session for each shape.
    Read it; never write into it."""
    from tests.replay_support import make_logs
    made: dict[tuple[int, int, int], Path] = {}

    def folder(n: int = 3, steps: int = 8, size: int = 96) -> Path:
        key = (n, steps, size)
        if key not in made:
            made[key] = tmp_path_factory.mktemp(f"synthetic_{n}x{steps}_{size}")
            make_logs(made[key], n=n, steps=steps, size=size)
        return made[key]
    return folder


def run_owmm(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None,
             timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run the real `owmm` console entry point in a subprocess."""
    return subprocess.run([sys.executable, "-m", "owmm_cli", *args], capture_output=True, text=True,
                          cwd=cwd or REPO, env={**os.environ, **(env or {})}, timeout=timeout)


def console_tool(name: str, package: str) -> str:
    """The path of a dependency's console script (`rerun`, `rosbags-convert`): beside this
    interpreter, else on PATH; skips the test when `package` did not install one."""
    exe = Path(sys.executable).with_name(name)
    found = str(exe) if exe.exists() else shutil.which(name)
    if not found:
        pytest.skip(f"the {name} CLI ({package}) is not installed")
    return found

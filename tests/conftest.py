"""Shared fixtures: seeded synthetic logs, written once per session."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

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

"""`owmm layout --foxglove`: the shipped Foxglove layout, written safely, and current with
what `foxglove.layouts` builds (when the foxglove extra is installed)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from owmm_logs import contract
from tests.conftest import run_owmm


def test_owmm_layout_writes_the_shipped_foxglove_layout(tmp_path: Path) -> None:
    from replayers.serve.layout import LAYOUT_FILE
    out = tmp_path / "owmm.json"
    proc = run_owmm("layout", "--foxglove", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes() == LAYOUT_FILE.read_bytes()
    text = json.dumps(json.loads(out.read_text()))
    for topic in (contract.ROBOT_DESCRIPTION, contract.ANNOTATIONS, contract.MARKERS, contract.RGB,
                  contract.DEPTH, contract.SCENE_IMAGES):
        assert f'"{topic}' in text, topic
    again = run_owmm("layout", "--foxglove", "-o", str(out))
    assert again.returncode == 2 and "--overwrite" in again.stderr and len(again.stderr.splitlines()) == 1
    assert run_owmm("layout", "--foxglove", "-o", str(out), "--overwrite").returncode == 0
    neither = run_owmm("layout", "-o", str(tmp_path / "x.json"))
    assert neither.returncode == 2 and "--foxglove" in neither.stderr


def test_the_shipped_foxglove_layout_is_current() -> None:
    pytest.importorskip("foxglove.layouts", reason="the foxglove extra (foxglove-sdk) is not installed")
    from replayers.serve.layout import LAYOUT_FILE, build_layout
    assert LAYOUT_FILE.read_text(encoding="utf-8") == build_layout(), \
        "regenerate: python -c 'from replayers.serve.layout import *; LAYOUT_FILE.write_text(build_layout())'"
    layout = json.loads(build_layout())
    top, bottom = layout["content"]["items"]
    titles = [item["content"].get("title") for item in top["content"]["items"]]
    assert titles[0] == "Head camera (what the robot saw)" and titles[2] == "World (what happened)"
    world = top["content"]["items"][2]["content"]["config"]
    assert world["layers"]["robot"]["topic"] == contract.ROBOT_DESCRIPTION

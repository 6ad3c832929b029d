"""Helpers of the export tests: simulated expert episodes, recorded once per session."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, TypedDict

from owmm_logs.agent.types import GroundTruth
from owmm_logs.vlm.base import ModelAnswer, ModelRequest
from owmm_logs.vlm.oracle import OracleModel


class _Size(TypedDict):
    width: int
    height: int


SMALL: _Size = {"width": 160, "height": 160}
# (split, seed, step limit). Train 19 and 20 stop at a step limit before the goal (before the
# place, before the pick); train 5 runs to its end with three steps whose labelled point left
# the view (dropped by the key-step rules). The others run to their end.
EPISODES = (("train", 5, 30), ("train", 19, 9), ("train", 20, 4), ("test", 0, 30), ("test", 1, 30))

def record_expert_logs(folder: Path) -> Path:
    """Record the `EPISODES` with the oracle into `folder` (160×160): the session fixture
    `expert_logs` (tests/conftest.py) does it once per test session."""
    from owmm_logs.vlm import load_model
    from recorders.pybullet_fetch.agent_loop import record_episode
    for split, seed, limit in EPISODES:
        record_episode(split, seed, load_model("oracle"), folder / f"{split}-{seed:06d}.mcap", max_steps=limit,
                       **SMALL)
    return folder


def tree_bytes(root: Path) -> dict[str, bytes]:
    """Every file under `root`, by relative path."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


class NoisyModel:
    """A deterministic imperfect model: the oracle's answer, with boxes moved, frames
    changed and actions swapped by a hash of the step id — scores that are not all 1."""

    model_id = "noisy"
    decoding: dict[str, Any] = {}

    def __init__(self) -> None:
        self._oracle = OracleModel()

    def answer(self, request: ModelRequest) -> ModelAnswer:
        gt = request.ground_truth
        assert gt is not None
        h = int(hashlib.sha256(request.step_id.encode()).hexdigest(), 16)
        if h % 7 == 0:
            return ModelAnswer(text="I am not sure what to do.", model_id=self.model_id)
        if gt.action == "search_scene_frame" and gt.frame is not None:
            frame = gt.frame if h % 3 else (gt.frame % 8) + 1
            return ModelAnswer(text=self._oracle.text_for(GroundTruth(gt.action, frame=frame)), model_id=self.model_id)
        assert gt.box is not None
        dx = float(h % 120) - 60.0
        x1, y1, x2, y2 = gt.box
        box = (min(max(x1 + dx, 0.0), 1000.0), y1, min(max(x2 + dx, 0.0), 1000.0), y2)
        action = gt.action if h % 5 else "nav_to_point" if gt.action != "nav_to_point" else "pick"
        return ModelAnswer(text=self._oracle.text_for(GroundTruth(action, box=box)), model_id=self.model_id)

    def close(self) -> None:
        pass

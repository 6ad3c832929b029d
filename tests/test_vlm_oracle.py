"""The oracle: ground truth in, the paper's answer format out, deterministically."""

from __future__ import annotations

import json

import pytest

from owmm_logs.agent.parse import parse_action
from owmm_logs.agent.types import GroundTruth
from owmm_logs.errors import ModelError
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import Model, ModelRequest
from tests.chat_server import make_prompt

PROMPT = make_prompt(0)


def ask(gt: GroundTruth | None, step: str = "ep7:3") -> str:
    return load_model("oracle").answer(ModelRequest(PROMPT, step, gt)).text


def test_is_a_model() -> None:
    model = load_model("oracle")
    assert isinstance(model, Model)
    assert model.model_id == "oracle" and model.decoding == {}


def test_search_answer_parses_back_to_the_ground_truth() -> None:
    gt = GroundTruth("search_scene_frame", frame=3)
    text = ask(gt)
    doc = json.loads(text)
    assert list(doc) == ["reasoning", "action", "action_information", "summarization"]
    assert doc["action"] == "search_scene_frame" and doc["action_information"] == 3
    assert "Image-3" in doc["reasoning"] and doc["summarization"]
    action = parse_action(text)
    assert action.valid and action.kind == "search_scene_frame" and action.frame == 3


@pytest.mark.parametrize("kind", ["nav_to_point", "pick", "place"])
def test_box_answers_parse_back(kind: str) -> None:
    gt = GroundTruth(kind, box=(100.0, 200.4, 300.0, 400.6))
    action = parse_action(ask(gt))
    assert action.valid and action.kind == kind and action.box is not None
    assert tuple(action.box) == (100, 200, 300, 401)


def test_deterministic_and_latency_free() -> None:
    gt = GroundTruth("pick", box=(1, 2, 3, 4))
    model = load_model("oracle")
    answers = [model.answer(ModelRequest(make_prompt(s), f"e:{s}", gt)) for s in range(3)]
    assert len({a.text for a in answers}) == 1
    assert all(a.latency_s is None and a.model_id == "oracle" for a in answers)


def test_reasoning_and_summarization_from_ground_truth_extra() -> None:
    gt = GroundTruth("place", box=(10, 10, 20, 20),
                     extra={"reasoning": "The sofa is right there.", "summarization": "Placed the cup."})
    doc = json.loads(ask(gt))
    assert doc["reasoning"] == "The sofa is right there." and doc["summarization"] == "Placed the cup."


@pytest.mark.parametrize("gt, words", [
    (None, "has no ground truth"),
    (GroundTruth("search_scene_frame"), "without a frame"),
    (GroundTruth("pick"), "without a box"),
    (GroundTruth("dance", box=(1, 2, 3, 4)), "not one of"),
    (GroundTruth("pick", box=(1, 2, 3000, 4)), "cannot be answered"),
])
def test_unanswerable_steps_name_the_step(gt: GroundTruth | None, words: str) -> None:
    with pytest.raises(ModelError, match=words) as info:
        ask(gt, step="ep7:3")
    assert "ep7:3" in str(info.value)

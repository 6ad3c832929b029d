"""The trivial baselines: spec strings, answers through the real parser, determinism."""

from __future__ import annotations

from collections import Counter

import pytest

from owmm_logs.agent.parse import parse_action
from owmm_logs.agent.types import GroundTruth
from owmm_logs.errors import ModelError, ModelSpecError
from owmm_logs.metrics import score_step
from owmm_logs.vlm import load_model, parse_spec
from owmm_logs.vlm.base import Model, ModelRequest
from tests.chat_server import make_prompt

PROMPT = make_prompt(0)


def test_specs_parse_and_load() -> None:
    assert parse_spec("baseline:center").target == "center"
    r = parse_spec("baseline:random?seed=12")
    assert (r.kind, r.target, dict(r.options)) == ("baseline", "random", {"seed": "12"})
    for spec in ("baseline:center", "baseline:random", "baseline:random?seed=3"):
        model = load_model(spec)
        assert isinstance(model, Model) and model.model_id.startswith("baseline:")
    assert load_model("baseline:random?seed=3").model_id == "baseline:random?seed=3"


@pytest.mark.parametrize("spec,words", [("baseline:middle", "unknown baseline"),
                                        ("baseline:center?seed=1", "takes no options"),
                                        ("baseline:random?seed=x", "integer"),
                                        ("baseline:random?size=3", "only seed")])
def test_bad_specs_say_why(spec: str, words: str) -> None:
    with pytest.raises(ModelSpecError, match=words):
        parse_spec(spec)


def test_center_answers_the_right_action_with_the_centre_box() -> None:
    model = load_model("baseline:center")
    nav = GroundTruth("nav_to_point", box=(100.0, 800.0, 140.0, 840.0), point=(1.0, 2.0, 0.0))
    action = parse_action(model.answer(ModelRequest(PROMPT, "e:1", nav)).text)
    assert action.valid and action.kind == "nav_to_point" and action.box == (480.0, 480.0, 520.0, 520.0)
    score = score_step(action, nav)
    assert score.decision and score.grounding == pytest.approx(1 - ((380 ** 2 + 320 ** 2) ** 0.5) / (1000 * 2 ** 0.5))
    search = GroundTruth("search_scene_frame", frame=6)
    found = parse_action(model.answer(ModelRequest(PROMPT, "e:0", search)).text)
    assert found.kind == "search_scene_frame" and found.frame == 6 and score_step(found, search).retrieval
    with pytest.raises(ModelError, match="no ground truth"):
        model.answer(ModelRequest(PROMPT, "e:2", None))


def test_random_is_valid_spread_and_the_same_for_the_same_step() -> None:
    model = load_model("baseline:random?seed=5")
    answers = [parse_action(model.answer(ModelRequest(PROMPT, f"ep:{k}")).text, num_frames=8) for k in range(400)]
    assert all(a.valid for a in answers)
    kinds = Counter(a.kind for a in answers)
    assert set(kinds) == {"search_scene_frame", "nav_to_point", "pick", "place"} and min(kinds.values()) > 60
    frames = {a.frame for a in answers if a.frame is not None}
    assert frames == set(range(1, 9))
    boxes = [a.box for a in answers if a.box is not None]
    assert all(0 <= b[0] < b[2] <= 1000 and 0 <= b[1] < b[3] <= 1000 for b in boxes)
    again = load_model("baseline:random?seed=5").answer(ModelRequest(PROMPT, "ep:17")).text
    assert again == model.answer(ModelRequest(PROMPT, "ep:17")).text       # whatever order steps come in
    other = load_model("baseline:random?seed=6")
    assert sum(other.answer(ModelRequest(PROMPT, f"ep:{k}")).text != model.answer(ModelRequest(PROMPT, f"ep:{k}")).text
               for k in range(20)) > 15

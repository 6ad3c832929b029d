"""The paper's modular baselines (planner + RoboPoint / PIVOT) against local fake
servers that answer in each model's published format, on logged steps."""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np
import pytest

from owmm_logs.errors import ModelSpecError
from owmm_logs.metrics import center_distance
from owmm_logs.vlm import load_model
from owmm_logs.vlm.grounders import ROBOPOINT_SUFFIX, parse_choice, parse_points
from owmm_logs.vlm.modular import grounding_instruction, task_names
from owmm_logs.vlm.spec import parse_spec
from replayers.replay import ReplayOptions, replay
from tests.chat_server import ChatServer, Reply
from tests.replay_support import lines, make_logs

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


GROUNDED = ("nav_to_point", "pick", "place")


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_logs(tmp_path_factory.mktemp("modular_logs"), n=1, steps=8, size=96)[0]


def _images(body: dict[str, Any]) -> list[np.ndarray]:
    out = []
    for p in body["messages"][0]["content"]:
        if p["type"] == "image_url":
            raw = base64.b64decode(p["image_url"]["url"].partition(",")[2])
            out.append(_present(cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)))
    return out


def _text(body: dict[str, Any]) -> str:
    return "".join(p.get("text", "") for p in body["messages"][0]["content"])


def test_spec_grammar() -> None:
    s = parse_spec("modular:planner=openai:http://h:1/v1#gpt-4o,grounder=robopoint:openai:http://h:2/v1#rp")
    assert s.kind == "modular" and dict(s.options) == {"planner": "openai:http://h:1/v1#gpt-4o",
                                                       "grounder": "robopoint",
                                                       "grounder_model": "openai:http://h:2/v1#rp"}
    for bad in ("modular:", "modular:planner=oracle", "modular:planner=oracle,grounder=sam:oracle",
                "modular:planner=oracle,grounder=pivot:", "modular:grounder=pivot:oracle"):
        with pytest.raises(ModelSpecError):
            parse_spec(bad)


def test_reformulated_instructions_name_one_thing() -> None:
    task = "Move the red mug from the kitchen table to the sofa."
    assert task_names(task) == ("red mug", "kitchen table", "sofa")
    assert "red mug" in grounding_instruction("pick", task, "")
    assert "free spot on the sofa" in grounding_instruction("place", task, "")
    assert "towards the kitchen table" in grounding_instruction("nav_to_point", task, "I searched the room.")
    assert "towards the sofa" in grounding_instruction("nav_to_point", task, "I picked the red mug.")


def test_answer_parsers_follow_the_published_formats() -> None:
    assert parse_points("[(0.25, 0.5), (0.75, 0.5)]") == [(0.25, 0.5), (0.75, 0.5)]
    assert parse_points("points: [(1.5, 0.2), (0.1, 0.2)]") == [(0.1, 0.2)]      # outside the image: dropped
    assert parse_choice('Arrow 3 is on the floor.\n{"points": [3, 7]}', 10) == [3, 7]
    assert parse_choice('{"points": [0, 11, 2]}', 10) == [2]


def test_robopoint_grounds_the_planners_actions(log: Path, tmp_path: Path) -> None:
    point = (0.62, 0.41)

    def robopoint(body: dict[str, Any]) -> Reply:
        text = _text(body)
        assert ROBOPOINT_SUFFIX in text and "Point to" in text and len(_images(body)) == 1
        return Reply(f"[({point[0] - 0.01:.2f}, {point[1]:.2f}), ({point[0] + 0.01:.2f}, {point[1]:.2f})]")

    with ChatServer(respond=robopoint) as srv:
        spec = f"modular:planner=oracle,grounder=robopoint:openai:{srv.url}#robopoint"
        result = replay([log], ReplayOptions(model=spec, run_dir=tmp_path / "run", progress=False))
        assert srv.errors == []
        assert srv.chat_count == 6                           # one per grounded step, none for searches
        views = [_images(r.body)[0] for r in srv.requests]
    assert all(v.shape[:2] == (96, 96) for v in views)       # the current view, not a scene frame
    recs = lines(tmp_path / "run" / "steps.jsonl")
    for r in recs:
        if r["ground_truth"]["action"] in GROUNDED:
            box = r["action"]["box"]
            assert r["action"]["valid"] and abs((box[0] + box[2]) / 2 - 620) <= 1 and abs((box[1] + box[3]) / 2 - 410) <= 1
            # scored by the same rule as any box: 1 − d/diag of the point to the label
            gt = r["ground_truth"]["box"]
            d = center_distance(box, gt)
            assert r["scores"]["grounding"] == pytest.approx(1 - d / (1000 * 2 ** 0.5), abs=1e-9)
        else:
            assert r["action"]["kind"] == "search_scene_frame" and r["scores"]["decision"] is True
    assert result.summary["metrics"]["decision_making"]["rate"] == 1.0
    assert result.summary["model"] == f"modular:planner=oracle,grounder=robopoint:openai:robopoint@127.0.0.1:{srv.port}"


def test_pivot_runs_its_iterative_visual_prompting(log: Path) -> None:
    picks = {10: [2, 5], 6: [4]}

    def pivot(body: dict[str, Any]) -> Reply:
        text = _text(body)
        assert '{"points": []}' in text and len(_images(body)) == 1
        n = 10 if sum(1 for r in seen if r == "x") % 2 == 0 else 6
        seen.append("x")
        return Reply(f"Arrows {picks[n]} end on the target.\n" + json.dumps({"points": picks[n]}))

    seen: list[str] = []
    from owmm_logs.reader import EpisodeReader
    from owmm_logs.vlm.base import ModelRequest
    from replayers.replay.step import EpisodeContext, rebuild_question
    with EpisodeReader(log) as r:
        ctx = EpisodeContext.of(str(log), r.episode, r.scene_frames)
        step = r.step(3)                                     # a pick
        q = rebuild_question(ctx, step, "")
        gt = step.ground_truth
    with ChatServer(respond=pivot) as srv:
        model = load_model(f"modular:planner=oracle,grounder=pivot:openai:{srv.url}#gpt-4o")
        ans = model.answer(ModelRequest(_present(q.prompt), "ep-0:3", gt))
        again = model.answer(ModelRequest(_present(q.prompt), "ep-0:3", gt))
        model.close()
        assert srv.errors == [] and srv.chat_count == 4      # n_iters = 2 rounds, twice
        drawn = [_images(x.body)[0] for x in srv.requests[:2]]
    ego = _present(cv2.imdecode(np.frombuffer(_present(q.prompt).images[-1].data, np.uint8), cv2.IMREAD_COLOR))
    assert all(d.shape == ego.shape and not np.array_equal(d, ego) for d in drawn)   # arrows drawn on the view
    rounds = ans.extra["grounder"]["rounds"]
    assert [len(x["candidates"]) for x in rounds] == [10, 6] and [x["chosen"] for x in rounds] == [[2, 5], [4]]
    # round 2 samples around round 1's choice; the answer is round 2's choice
    chosen1 = np.array(rounds[0]["candidates"])[[1, 4]]
    c1, s1 = chosen1.mean(axis=0), np.maximum(chosen1.std(axis=0), 10 * 96 / 512)
    c2 = np.array(rounds[1]["candidates"])
    assert np.all(np.abs(c2 - c1) <= 5 * s1 + 0.01)            # the refitted Gaussian, not the first one
    final = c2[3] / 96.0
    assert ans.extra["point"] == pytest.approx(list(final), abs=1e-3)
    box = json.loads(json.loads(ans.text)["action_information"])[0]
    assert abs((box[0] + box[2]) / 2 - 1000 * final[0]) <= 1.5 and abs((box[1] + box[3]) / 2 - 1000 * final[1]) <= 1.5
    assert again.text == ans.text                              # seeded by the step: the same candidates again


class _Said:
    """A model that gives one fixed answer with a fixed latency (what a cassette replays)."""

    def __init__(self, text: str, latency_s: float | None, extra: dict[str, Any] | None = None) -> None:
        self.text, self.latency_s, self.extra, self.asked = text, latency_s, extra or {}, 0

    model_id = "said"
    decoding: dict[str, Any] = {}

    def answer(self, request: Any) -> Any:
        from owmm_logs.vlm.base import ModelAnswer
        self.asked += 1
        return ModelAnswer(self.text, self.model_id, self.latency_s, extra=dict(self.extra))

    def close(self) -> None:
        pass


def test_a_point_at_the_edge_stays_the_box_centre_and_the_time_is_both_models() -> None:
    from owmm_logs.agent.parse import format_answer, parse_action
    from owmm_logs.vlm.base import ModelRequest
    from owmm_logs.vlm.modular import ModularModel
    from tests.chat_server import make_prompt
    planner = _Said(format_answer("pick", box=(100, 100, 200, 200), reasoning="r", summarization="s"), 0.5,
                    {"finish_reason": "stop", "attempts": 2, "layout": "interleaved", "served_model": "gpt-4o"})
    grounder = _Said("[(0.0, 0.999)]", 0.25)
    ans = ModularModel(planner, "robopoint", grounder).answer(ModelRequest(make_prompt(), "ep:0"))
    action = parse_action(ans.text)
    assert action.valid and action.kind == "pick" and grounder.asked == 1
    assert action.center == pytest.approx((0.0, 999.0), abs=0.5)      # not (2.5, 997.5): the box is not cut
    assert ans.latency_s == pytest.approx(0.75)                         # planner and grounder together
    assert ans.extra["finish_reason"] == "stop" and ans.extra["attempts"] == 2
    assert ans.extra["served_model"] == "gpt-4o" and ans.extra["layout"] == "interleaved"
    # a part that measured no time (a cassette replay) leaves the step's time unmeasured
    ans = ModularModel(planner, "robopoint", _Said("[(0.5, 0.5)]", None)).answer(ModelRequest(make_prompt(), "ep:0"))
    assert ans.latency_s is None

"""Action parsing: real-world answer shapes, properties, canonical answers, action records."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from owmm_logs import contract, digest
from owmm_logs.agent import (
    MAX_ANSWER_CHARS,
    Action,
    Target,
    action_from_record,
    action_record,
    format_answer,
    parse_action,
)

R = "I can see the cracker box on the counter."
S = "I am getting closer to the counter."
BODY = f'"reasoning": "{R}", "action": "pick", "action_information": "[[100, 200, 300, 400]]", "summarization": "{S}"'
PICK = Action(valid=True, kind="pick", box=(100.0, 200.0, 300.0, 400.0), reasoning=R, summarization=S)


def _ok(kind, box=None, frame=None, reasoning=None, summarization=None):
    return Action(valid=True, kind=kind, box=box, frame=frame, reasoning=reasoning,
                  summarization=summarization)


# (answer text, expected Action) for valid answers, (answer text, error substring) for invalid
VALID = [
    ("bare JSON", "{" + BODY + "}", PICK),
    ("json fence", "```json\n{" + BODY + "}\n```", PICK),
    ("plain fence", "```\n{" + BODY + "}\n```", PICK),
    ("prose before and after", "Here is my decision:\n{" + BODY + "}\nLet me know if you need more.", PICK),
    ("indented, raw newlines inside strings", "{\n    " + BODY.replace(", ", ",\n    ") + "\n}", PICK),
    ("python dict quoting",
     "{'reasoning': \"the robot's view shows it\", 'action': 'place', "
     "'action_information': [[10, 20, 30, 40]], 'summarization': None}",
     _ok("place", (10.0, 20.0, 30.0, 40.0), reasoning="the robot's view shows it")),
    ("python True/False and trailing comma",
     "{'action': 'pick', 'action_information': [1, 2, 3, 4], 'done': False, 'ok': True,}",
     _ok("pick", (1.0, 2.0, 3.0, 4.0))),
    ("flat list box", '{"action": "nav_to_point", "action_information": [5, 6, 7, 8]}',
     _ok("nav_to_point", (5.0, 6.0, 7.0, 8.0))),
    ("nested list box", '{"action": "nav_to_point", "action_information": [[5, 6, 7, 8]]}',
     _ok("nav_to_point", (5.0, 6.0, 7.0, 8.0))),
    ("string nested box", '{"action": "place", "action_information": "[[1,2,3,4]]"}',
     _ok("place", (1.0, 2.0, 3.0, 4.0))),
    ("<box> nested string", '{"action": "place", "action_information": "<box>[[1, 2, 3, 4]]</box>"}',
     _ok("place", (1.0, 2.0, 3.0, 4.0))),
    ("<box> bare numbers", '{"action": "place", "action_information": "<box>1,2,3,4</box>"}',
     _ok("place", (1.0, 2.0, 3.0, 4.0))),
    ("corner pairs", '{"action": "pick", "action_information": "(10,20),(30,40)"}',
     _ok("pick", (10.0, 20.0, 30.0, 40.0))),
    ("float box", '{"action": "pick", "action_information": [[10.5, 20.25, 30, 1000]]}',
     _ok("pick", (10.5, 20.25, 30.0, 1000.0))),
    ("frame int", '{"action": "search_scene_frame", "action_information": 3}',
     _ok("search_scene_frame", frame=3)),
    ("frame digit string", '{"action": "search_scene_frame", "action_information": "3"}',
     _ok("search_scene_frame", frame=3)),
    ("frame Image-N", '{"action": "search_scene_frame", "action_information": "Image-8"}',
     _ok("search_scene_frame", frame=8)),
    ("action spelled loosely", '{"Action": " Nav to point ", "action_information": [1, 2, 3, 4]}',
     _ok("nav_to_point", (1.0, 2.0, 3.0, 4.0))),
    ("null json literals in dict quoting",
     "{'action': 'pick', 'action_information': [[1, 2, 3, 4]], 'summarization': null}",
     _ok("pick", (1.0, 2.0, 3.0, 4.0))),
    ("draft then final answer",
     'Draft: {"action": "pick", "action_information": [1,2,3,4]} Final: {"action": "place", "action_information": [5,6,7,8]}',
     _ok("place", (5.0, 6.0, 7.0, 8.0))),
    ("double-encoded JSON string",
     json.dumps('{"action": "search_scene_frame", "action_information": 2}'),
     _ok("search_scene_frame", frame=2)),
    ("braces inside strings", '{"reasoning": "a } and a { inside", "action": "pick", "action_information": [1,2,3,4]}',
     _ok("pick", (1.0, 2.0, 3.0, 4.0), reasoning="a } and a { inside")),
    ("paper's own label", format_answer("search_scene_frame", frame=5, reasoning=R, summarization=S),
     _ok("search_scene_frame", frame=5, reasoning=R, summarization=S)),
]

INVALID = [
    ("empty", "", "empty answer"),
    ("whitespace", "  \n\t ", "empty answer"),
    ("garbage", "I am not sure what to do here.", "no JSON object"),
    ("truncated", '{"reasoning": "I see the box", "action": "pick", "action_information": "[[1', "truncated"),
    ("truncated in fence", "```json\n{\"action\": \"pick\",\n", "truncated"),
    ("not json", "{this is not json at all}", "neither JSON nor a Python dict"),
    ("no action key", '{"reasoning": "hm", "action_information": [1,2,3,4]}', "no 'action' key"),
    ("unknown action", '{"action": "fly", "action_information": [1,2,3,4]}', "unknown action 'fly'"),
    ("empty action", '{"action": "", "action_information": [1,2,3,4]}', "empty"),
    ("action not a string", '{"action": {"name": "pick"}, "action_information": [1,2,3,4]}', "unknown action"),
    ("missing box", '{"action": "pick"}', "box missing"),
    ("short box", '{"action": "pick", "action_information": [[1, 2, 3]]}', "4 numbers"),
    ("point instead of box", '{"action": "nav_to_point", "action_information": [500, 600]}', "4 numbers"),
    ("long box", '{"action": "pick", "action_information": [1, 2, 3, 4, 5]}', "4 numbers"),
    ("non-numeric box", '{"action": "pick", "action_information": [[1, 2, "x", 4]]}', "not a number"),
    ("non-numeric box string", '{"action": "pick", "action_information": "[[1, 2, abc, 4]]"}', "not numeric"),
    ("bool in box", '{"action": "pick", "action_information": [true, 2, 3, 4]}', "not a number"),
    ("out of range box", '{"action": "pick", "action_information": [[1, 2, 3, 1001]]}', "outside 0–1000"),
    ("negative box", '{"action": "pick", "action_information": [[-1, 2, 3, 4]]}', "outside 0–1000"),
    ("pixel box on 1000+", '{"action": "pick", "action_information": [[900, 900, 1200, 1300]]}', "outside 0–1000"),
    ("NaN box", '{"action": "pick", "action_information": [NaN, 2, 3, 4]}', "finite"),
    ("inverted box (xywh-looking)", '{"action": "pick", "action_information": [[500, 500, 100, 100]]}', "x2 < x1"),
    ("two boxes", '{"action": "pick", "action_information": [[1,2,3,4],[5,6,7,8]]}', "2 boxes"),
    ("box as object", '{"action": "pick", "action_information": {"x1": 1}}', "object"),
    ("frame out of range", '{"action": "search_scene_frame", "action_information": 9}', "outside 1…8"),
    ("frame zero", '{"action": "search_scene_frame", "action_information": "0"}', "outside 1…8"),
    ("frame word", '{"action": "search_scene_frame", "action_information": "the third one"}', "not an integer"),
    ("frame missing", '{"action": "search_scene_frame"}', "frame index missing"),
    ("frame is a box", '{"action": "search_scene_frame", "action_information": "<box>[[1,2,3,4]]</box>"}', "not an integer"),
    ("too long", "x" * (MAX_ANSWER_CHARS + 1), "too long"),
]


@pytest.mark.parametrize("text, expected", [c[1:] for c in VALID], ids=[c[0] for c in VALID])
def test_valid_answer_shapes(text, expected):
    assert parse_action(text) == expected


@pytest.mark.parametrize("text, why", [c[1:] for c in INVALID], ids=[c[0] for c in INVALID])
def test_invalid_answer_shapes(text, why):
    a = parse_action(text)
    assert not a.valid
    assert a.error and why in a.error, a.error
    assert a.box is None and a.frame is None


def test_invalid_answers_keep_what_could_be_read():
    a = parse_action('{"reasoning": "r", "action": "pick", "action_information": [1, 2], "summarization": "s"}')
    assert not a.valid and a.kind == "pick" and a.reasoning == "r" and a.summarization == "s"
    assert a.error.startswith("pick:")


def test_num_frames_bounds_the_frame_index():
    text = '{"action": "search_scene_frame", "action_information": 10}'
    assert not parse_action(text).valid
    assert parse_action(text, num_frames=12).frame == 10


def test_xywh_is_opt_in():
    text = '{"action": "pick", "action_information": [[500, 500, 100, 200]]}'
    assert not parse_action(text).valid
    a = parse_action(text, box_format="xywh")
    assert a.valid and a.box == (500.0, 500.0, 600.0, 700.0)
    assert not parse_action('{"action": "pick", "action_information": [[950, 0, 100, 10]]}',
                            box_format="xywh").valid          # x + w beyond 1000
    assert not parse_action(text, box_format="cxcywh").valid


def test_non_text_input_is_an_invalid_action():
    assert not parse_action(None).valid
    assert parse_action(b'{"action": "search_scene_frame", "action_information": 1}').frame == 1


def test_center_and_json_round_trip():
    assert PICK.center == (200.0, 300.0)
    assert Action(valid=False, error="x").center is None
    for a in (PICK, Action(valid=False, kind="pick", error="bad box"), _ok("search_scene_frame", frame=2)):
        assert Action.from_json(json.loads(json.dumps(a.to_json()))) == a


# --- properties -------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(st.text(max_size=2000))
def test_never_raises_on_arbitrary_text(text):
    a = parse_action(text)
    assert isinstance(a, Action)
    assert a.valid == (a.error is None)


_FRAGMENTS = st.sampled_from(['{', '}', '[', ']', '"', "'", '\\', ':', ',', '(', ')', 'a', '1',
                              '{"action": "pick", ', '"action_information": [[', '<box>', '```json\n',
                              'null', 'True', '\n', ' '])


@settings(max_examples=60, deadline=None)
@given(st.lists(_FRAGMENTS, min_size=1, max_size=50), st.integers(min_value=1, max_value=40_000))
def test_never_raises_on_huge_structured_noise(pieces, repeat):
    text = "".join(pieces) * max(1, repeat // len(pieces))
    a = parse_action(text)
    assert isinstance(a, Action) and a.valid == (a.error is None)


ADVERSARIAL = {
    "1MB braces": "{" * 1_000_000,
    "1MB prose": "a" * 1_000_000,
    "many objects": "{}" * 49_000,
    "escapes": '{"a": "' + "\\\\" * 45_000 + '"}',
    "big literals": "{'a': [" + "1," * 8000 + "]}" * 5,
    "deep tuples": ("{'x': " + "(" * 200 + "1" + ")" * 200 + "}") * 100,
    "deep lists": "{" + "[" * 90_000 + "}",
    "long box string": '{"action": "pick", "action_information": "' + "1," * 45_000 + '"}',
}
"""Answers built to stall a parser (bench/bench_parse.py times them)."""


@pytest.mark.parametrize("text", list(ADVERSARIAL.values()), ids=list(ADVERSARIAL))
def test_adversarial_inputs_are_invalid_actions(text):
    """(How fast they are parsed is measured by bench/bench_parse.py.)"""
    a = parse_action(text)
    assert not a.valid and a.error


_coord = st.integers(min_value=0, max_value=1000)


@st.composite
def _valid_actions(draw):
    kind = draw(st.sampled_from(contract.ACTIONS))
    text = st.text(max_size=200)
    reasoning, summarization = draw(text), draw(text)
    if kind == "search_scene_frame":
        return Action(valid=True, kind=kind, frame=draw(st.integers(1, 8)),
                      reasoning=reasoning, summarization=summarization)
    x1, x2 = sorted((draw(_coord), draw(_coord)))
    y1, y2 = sorted((draw(_coord), draw(_coord)))
    return Action(valid=True, kind=kind, box=(float(x1), float(y1), float(x2), float(y2)),
                  reasoning=reasoning, summarization=summarization)


def _answer(a: Action) -> str:
    assert a.kind is not None and a.reasoning is not None and a.summarization is not None
    return format_answer(a.kind, box=a.box, frame=a.frame, reasoning=a.reasoning,
                         summarization=a.summarization)


@settings(max_examples=200, deadline=None)
@given(_valid_actions())
def test_round_trip_through_the_paper_format(a):
    assert parse_action(_answer(a)) == a


@settings(max_examples=100, deadline=None)
@given(_valid_actions(), st.sampled_from(["```json\n{}\n```", "Sure! {}", "{}\nThat's my answer.",
                                          "<answer>{}</answer>"]))
def test_round_trip_survives_wrapping_and_dict_quoting(a, wrapper):
    assert parse_action(wrapper.replace("{}", _answer(a))) == a
    as_python = repr(json.loads(_answer(a)))      # single quotes, as Python prints a dict
    assert parse_action(as_python) == a


# --- canonical answers ------------------------------------------------------------
def test_format_answer_is_the_paper_format():
    text = format_answer("pick", box=(10.4, 20.6, 30, 40), reasoning="r", summarization="s")
    d = json.loads(text)
    assert list(d) == ["reasoning", "action", "action_information", "summarization"]
    assert d["action_information"] == "[[10, 21, 30, 40]]"
    assert json.loads(d["action_information"]) == [[10, 21, 30, 40]]
    assert json.loads(format_answer("search_scene_frame", frame=4))["action_information"] == 4


@pytest.mark.parametrize("kwargs", [
    {"kind": "fly"},
    {"kind": "pick"},
    {"kind": "pick", "box": (1, 2, 3)},
    {"kind": "pick", "box": (1, 2, 3, 1200)},
    {"kind": "pick", "box": (300, 2, 100, 4)},
    {"kind": "pick", "box": (1, 2, float("nan"), 4)},
    {"kind": "search_scene_frame"},
    {"kind": "search_scene_frame", "frame": 0},
    {"kind": "search_scene_frame", "frame": True},
])
def test_format_answer_refuses_bad_actions(kwargs):
    with pytest.raises(ValueError):
        format_answer(**kwargs)


# --- action records ---------------------------------------------------------------
def test_action_record_with_target_round_trips():
    target = Target(valid=True, point=(1.0, 2.0, 0.5), pixel=(256.5, 300.0), depth_m=1.25,
                    depth_source="center")
    rec = action_record(PICK, 4, target)
    assert rec["schema"] == contract.ACTION_SCHEMA and rec["step"] == 4
    assert rec["valid"] is True and rec["kind"] == "pick" and rec["box"] == [100.0, 200.0, 300.0, 400.0]
    assert rec["target"]["point"] == [1.0, 2.0, 0.5] and rec["target"]["frame_id"] == "map"
    back = json.loads(digest.dumps(rec))
    assert action_from_record(back) == (PICK, target)


def test_action_record_of_an_invalid_answer():
    a = parse_action("no idea")
    rec = action_record(a, 0, None)
    assert rec["valid"] is False and rec["error"] and rec["target"] is None
    assert json.loads(digest.dumps(rec))["error"] == a.error
    assert action_from_record(rec) == (a, None)

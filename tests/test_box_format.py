"""Box conventions: ``[[x1, y1, x2, y2]]`` (the prompt's, our ground truth's) and
``[[x, y, w, h]]`` (the authors' training labels). Every model takes ``box_format``; its
answers are parsed in it, else in the input's convention; our own answerers write their
boxes in the convention they are parsed in."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from owmm_logs.agent.parse import format_answer, parse_action
from owmm_logs.agent.types import GroundTruth
from owmm_logs.errors import ModelSpecError
from owmm_logs.vlm import load_model, model_box_format, parse_model_options
from owmm_logs.vlm.base import ModelAnswer, ModelRequest, answering_in
from replayers.replay import ReplayOptions, replay
from replayers.replay.breaker import CircuitBreaker
from tests.chat_server import make_prompt
from tests.conftest import run_owmm
from tests.replay_support import lines, make_logs, rewrite_log

PROMPT = make_prompt(0)
BOX = (100.4, 200.6, 300.2, 450.5)
PICK = GroundTruth("pick", box=BOX)


def _info(text: str) -> list[float]:
    return json.loads(json.loads(text)["action_information"])[0]


def test_format_answer_writes_either_convention_and_parse_reads_it_back() -> None:
    xyxy, xywh = format_answer("pick", box=BOX), format_answer("pick", box=BOX, box_format="xywh")
    assert _info(xyxy) == [100, 201, 300, 451] and _info(xywh) == [100, 201, 200, 250]
    assert parse_action(xywh, box_format="xywh").box == parse_action(xyxy).box == (100.0, 201.0, 300.0, 451.0)
    assert parse_action(xywh).box == (100.0, 201.0, 200.0, 250.0)      # read as xyxy: another box …
    assert not parse_action(format_answer("pick", box=(600, 200, 900, 400), box_format="xywh")).valid  # … or none
    with pytest.raises(ValueError, match="box_format"):
        format_answer("pick", box=BOX, box_format="cxcywh")


SPECS = ["oracle", "baseline:center", "baseline:random?seed=2", "openai:http://127.0.0.1:9/v1#m", "hf:ckpt",
         "modular:planner=oracle,grounder=robopoint:oracle", "cassette:c",
         "cassette:c?mode=record-new&model=openai:http://127.0.0.1:9/v1#m"]


@pytest.mark.parametrize("spec", SPECS)
def test_every_spec_takes_box_format(spec: str) -> None:
    assert parse_model_options(spec, ["box_format=xywh"]) == {"box_format": "xywh"}
    assert parse_model_options(spec, ["box_format=none"]) == {"box_format": None}
    with pytest.raises(ModelSpecError, match="box_format must be one of xywh, xyxy"):
        parse_model_options(spec, ["box_format=xy"])


@pytest.mark.parametrize("spec", ["oracle", "baseline:center", "baseline:random?seed=2",
                                  "openai:http://127.0.0.1:9/v1#m", "modular:planner=oracle,grounder=robopoint:oracle"])
def test_the_loaded_model_carries_its_box_format(spec: str) -> None:
    for value in ("xywh", "xyxy", None):
        model = load_model(spec, **({} if value is None else {"box_format": value}))
        try:
            # None: the input's
            assert model.box_format == model_box_format(model) == value  # type: ignore[attr-defined]  # load_model sets box_format on the backend it opens
            assert CircuitBreaker(model).box_format == value
        finally:
            model.close()
    with pytest.raises(ModelSpecError, match="box_format"):
        load_model(spec, box_format="yxyx")


def test_a_cassette_carries_it_in_both_modes(tmp_path: Path) -> None:
    rec = load_model(f"cassette:{tmp_path}", mode="record-new", model="oracle", box_format="xywh")
    answer = rec.answer(ModelRequest(PROMPT, "e:0", PICK, "xywh"))
    rec.close()
    assert rec.box_format == "xywh" and _info(answer.text) == [100, 201, 200, 250]  # type: ignore[attr-defined]  # load_model sets box_format on the backend it opens
    again = load_model(f"cassette:{tmp_path}", box_format="xywh")
    assert again.box_format == "xywh"  # type: ignore[attr-defined]  # load_model sets box_format on the backend it opens
    assert again.answer(ModelRequest(PROMPT, "e:0", PICK)).text == answer.text
    assert load_model(f"cassette:{tmp_path}").box_format is None  # type: ignore[attr-defined]  # load_model sets box_format on the backend it opens


@pytest.mark.parametrize("command", ["replay", "record"])
def test_cli_bad_box_format_is_one_line_exit_2(command: str, tmp_path: Path) -> None:
    log = make_logs(tmp_path / "logs", n=1, steps=1)[0]
    args = [str(log), "--model", "oracle"] if command == "replay" else ["--policy", "oracle"]
    res = run_owmm(command, *args, "--model-option", "box_format=ltrb", "-o", str(tmp_path / "out"))
    assert res.returncode == 2 and res.stderr.startswith("owmm: error: ") and res.stderr.count("\n") == 1
    assert "box_format" in res.stderr and "xywh, xyxy" in res.stderr and not (tmp_path / "out").exists()


@pytest.mark.parametrize("spec", ["oracle", "baseline:center", "baseline:random?seed=5"])
@pytest.mark.parametrize("fmt", ["xyxy", "xywh"])
def test_our_answerers_write_the_convention_they_are_parsed_in(spec: str, fmt: str) -> None:
    """The request's convention (a replay's: the model's option, else the input's), or the
    model's own option: either way its answer parses to the same box."""
    plain = load_model(spec).answer(ModelRequest(PROMPT, "ep:4", PICK))
    reference = parse_action(plain.text)
    assert reference.valid
    for model, request in ((load_model(spec), ModelRequest(PROMPT, "ep:4", PICK, fmt)),
                           (load_model(spec, box_format=fmt), ModelRequest(PROMPT, "ep:4", PICK))):
        text = model.answer(request).text
        assert parse_action(text, box_format=fmt) == reference
        if reference.box is not None and fmt == "xywh":
            x1, y1, x2, y2 = reference.box
            assert _info(text) == [x1, y1, x2 - x1, y2 - y1]
    if spec == "oracle":
        assert reference.box == (100.0, 201.0, 300.0, 451.0)


def test_an_answerer_built_on_the_oracle_writes_the_step_convention() -> None:
    """`OracleModel.text_for` without a box_format (how the baselines built on it call it)
    writes the convention of the answer being made (`answering_in`: a replay step's)."""
    from owmm_logs.vlm.oracle import OracleModel
    oracle = OracleModel()
    assert _info(oracle.text_for(PICK)) == [100, 201, 300, 451]
    with answering_in("xywh"):
        assert _info(oracle.text_for(PICK)) == [100, 201, 200, 250]
        assert _info(oracle.text_for(PICK, box_format="xyxy")) == [100, 201, 300, 451]
    assert _info(oracle.text_for(PICK)) == [100, 201, 300, 451]


class _Planner:
    """A planner that answers a box (xyxy, as the prompt asks) and a grounder that points."""
    model_id = "planner"
    decoding: dict[str, Any] = {}

    def answer(self, request: ModelRequest) -> ModelAnswer:
        return ModelAnswer(format_answer("pick", box=(10, 10, 20, 20), reasoning="r"), self.model_id)

    def close(self) -> None:
        pass


class _Grounder(_Planner):
    model_id = "grounder"

    def answer(self, request: ModelRequest) -> ModelAnswer:
        return ModelAnswer("[(0.25, 0.5)]", self.model_id)


def test_a_modular_answer_is_written_in_the_convention_it_is_parsed_in() -> None:
    from owmm_logs.vlm.modular import ModularModel
    model = ModularModel(_Planner(), "robopoint", _Grounder())
    # the planner answers as the prompt shows
    model.planner.box_format = "xyxy"  # type: ignore[attr-defined]  # the option load_model would set
    for fmt in ("xyxy", "xywh"):
        text = model.answer(ModelRequest(PROMPT, "e:1", None, fmt)).text
        action = parse_action(text, box_format=fmt)
        assert action.valid and action.center == (250.0, 500.0)
        assert _info(text) == ([245, 495, 255, 505] if fmt == "xyxy" else [245, 495, 10, 10])


# --- replay: the log's convention, the dataset's, or the model's option ----------------------------
class _Fixed:
    """A served model stand-in that always answers one text."""

    def __init__(self, text: str) -> None:
        self.text, self.model_id = text, "fixed"
        self.decoding: dict[str, Any] = {}
        self.box_format: str | None = None     # no option: the input's convention

    def answer(self, request: ModelRequest) -> ModelAnswer:
        return ModelAnswer(self.text, self.model_id)

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A log as logs are (no box_format: xyxy), and its copy whose episode record says xywh."""
    root = tmp_path_factory.mktemp("bf_logs")
    plain = make_logs(root, n=1, steps=6)[0]

    def xywh(info: Any) -> Any:
        return replace(info, extra={**info.extra, "box_format": "xywh"})
    return plain, rewrite_log(plain, root / "xywh.mcap", lambda i, t, r: r, episode=xywh)


def test_a_log_says_its_convention_absent_is_xyxy(logs: tuple[Path, Path], tmp_path: Path) -> None:
    from owmm_logs.reader import EpisodeReader
    from replayers.replay.step import episode_box_format
    plain, xywh = logs
    for log, fmt in ((plain, "xyxy"), (xywh, "xywh")):
        with EpisodeReader(log) as r:
            assert episode_box_format(r.episode) == fmt
        run = tmp_path / fmt
        res = replay([str(log)], ReplayOptions(model="oracle", run_dir=run, progress=False))
        assert res.exit_code == 0 and res.summary["box_format"] == fmt and res.summary["box_formats"] == [fmt]
        steps = lines(run / "steps.jsonl")
        assert steps and all(s["answer"]["box_format"] == fmt and s["scores"]["decision"] for s in steps)
        boxes = [s for s in steps if s["ground_truth"]["box"] is not None]
        assert boxes and all(s["scores"]["distance"] < 1.0 for s in boxes)      # the oracle stays perfect
        assert json.loads((run / "run.json").read_text())["box_format"] is None    # no option: each input's
    with EpisodeReader(xywh) as r:
        assert episode_box_format(replace(r.episode, extra={"model_options": {"box_format": "xywh"}})) == "xywh"


def test_the_model_option_overrides_the_input(logs: tuple[Path, Path], tmp_path: Path) -> None:
    from owmm_logs.reader import EpisodeReader
    from replayers.replay.step import EpisodeContext, replay_step
    _, xywh = logs
    xyxy_text = format_answer("pick", box=(600, 200, 900, 400))
    with EpisodeReader(xywh) as r:
        ctx = EpisodeContext.of(str(xywh), r.episode, r.scene_frames)
        step = next(iter(r))
        as_log = replay_step(ctx, step, "", _Fixed(xyxy_text))[0]          # read as the log's xywh: wrong
        fixed = _Fixed(xyxy_text)
        fixed.box_format = "xyxy"
        as_model = replay_step(ctx, step, "", fixed)[0]
    assert as_log["answer"]["box_format"] == "xywh" and not as_log["action"]["valid"]
    assert as_model["answer"]["box_format"] == "xyxy" and as_model["action"]["box"] == [600, 200, 900, 400]


def test_resume_needs_the_same_box_format(logs: tuple[Path, Path], tmp_path: Path) -> None:
    plain, _ = logs
    run = tmp_path / "run"
    replay([str(plain)], ReplayOptions(model="oracle", run_dir=run, progress=False,
                                       model_options={"box_format": "xyxy"}))
    assert json.loads((run / "run.json").read_text())["box_format"] == "xyxy"
    from replayers.replay.runner import ReplayError
    with pytest.raises(ReplayError, match="box_format"):
        replay([str(plain)], ReplayOptions(model="oracle", run_dir=run, progress=False, resume=True,
                                           model_options={"box_format": "xywh"}))
    again = replay([str(plain)], ReplayOptions(model="oracle", run_dir=run, progress=False, resume=True,
                                               model_options={"box_format": "xyxy"}))
    assert again.exit_code == 0

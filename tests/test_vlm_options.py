"""Backend options are typed and checked up front: one line, exit 2, for a mistyped value."""

from __future__ import annotations

from pathlib import Path

import pytest

from owmm_logs.errors import ModelSpecError
from owmm_logs.vlm import load_model, parse_model_options
from owmm_logs.vlm.options import check_options
from tests.chat_server import ChatServer
from tests.conftest import run_owmm
from tests.replay_support import make_logs


def test_command_line_values_are_typed_per_backend() -> None:
    opts = parse_model_options("openai:http://127.0.0.1:9/v1#m",
                               ["read_timeout_s=30", "retries=0", "layout=interleaved", "max_tokens=512",
                                "api_key_env=MY_KEY", "backoff_s=0"])
    assert opts == {"read_timeout_s": 30.0, "retries": 0, "layout": "interleaved", "max_tokens": 512,
                    "api_key_env": "MY_KEY", "backoff_s": 0.0}
    assert isinstance(opts["read_timeout_s"], float) and isinstance(opts["retries"], int)
    assert parse_model_options("hf:ckpt", ["device=cpu", "max_new_tokens=8", "dtype=none"]) == \
        {"device": "cpu", "max_new_tokens": 8, "dtype": None}
    # a recording cassette passes its options to the inner model, so they are the inner model's
    assert parse_model_options("cassette:c?mode=record-new&model=openai:http://h:1/v1#m", ["retries=1"]) == \
        {"retries": 1}


@pytest.mark.parametrize("spec, item, message", [
    ("openai:http://h:1/v1#m", "read_timeout_s=abc", "option read_timeout_s must be a number > 0, not 'abc'"),
    ("openai:http://h:1/v1#m", "max_tokens=1.5", "option max_tokens must be an integer ≥ 1, not 1.5"),
    ("openai:http://h:1/v1#m", "read_timeout_s=0", "must be a number > 0"),
    ("openai:http://h:1/v1#m", "read_timeout_s=nan", "must be a number > 0"),
    ("openai:http://h:1/v1#m", "retries=-1", "retries must be an integer ≥ 0"),
    ("openai:http://h:1/v1#m", "layout=sideways", "layout must be one of auto, interleaved, placeholder"),
    ("openai:http://h:1/v1#m", "read_timout_s=3", "unknown option read_timout_s (known: model,"),
    ("openai:http://h:1/v1#m", "retries", "expected KEY=VALUE"),
    ("hf:x", "max_new_tokens=ten", "max_new_tokens must be an integer ≥ 1, not 'ten'"),
    ("oracle", "retries=2", "oracle model: unknown option retries (known: box_format)"),
    ("oracle", "box_format=cxcywh", "option box_format must be one of xywh, xyxy, not 'cxcywh'"),
    ("hf:x", "box_format=XYWH", "option box_format must be one of xywh, xyxy"),
    ("cassette:c", "retries=2", "a replay-only cassette takes no --model-option"),
])
def test_bad_values_are_one_error_naming_the_option(spec: str, item: str, message: str) -> None:
    with pytest.raises(ModelSpecError) as err:
        parse_model_options(spec, [item])
    assert message in str(err.value) and "\n" not in str(err.value)


def test_python_values_are_checked_too() -> None:
    assert check_options("openai", {"max_tokens": 2.0, "read_timeout_s": 3}) == {"max_tokens": 2,
                                                                                 "read_timeout_s": 3.0}
    for bad in ({"max_tokens": 1.5}, {"max_tokens": True}, {"read_timeout_s": "3"}, {"retries": None}):
        with pytest.raises(ModelSpecError):
            check_options("openai", bad)
    with pytest.raises(ModelSpecError, match="max_tokens must be an integer"):
        load_model("openai:http://127.0.0.1:9/v1#m", max_tokens=1.5)


def test_recorded_options_are_canonical_and_never_the_key() -> None:
    from owmm_logs.vlm import recorded_model_options
    got = recorded_model_options("openai:http://h:1/v1#m", {"retries": 1.0, "api_key_env": "sk-pasted-key",
                                                           "layout": "interleaved", "read_timeout_s": 30})
    assert got == {"layout": "interleaved", "read_timeout_s": 30.0, "retries": 1}
    assert list(got) == sorted(got) and isinstance(got["retries"], int) and isinstance(got["read_timeout_s"], float)
    assert recorded_model_options("hf:ckpt", {"device": None, "max_new_tokens": 8}) == {"max_new_tokens": 8}
    assert recorded_model_options("cassette:c?mode=record-new&model=openai:http://h:1/v1#m",
                                  {"api_key_env": "K", "seed": 3}) == {"seed": 3}
    assert recorded_model_options("oracle", {}) == {}
    # a bare cassette (no backend table) passes Python options through, never a secret one
    assert recorded_model_options("cassette:c", {"api_key_env": "sk-pasted", "seed": 3}) == {"seed": 3}
    with pytest.raises(ModelSpecError, match="max_tokens must be an integer"):
        recorded_model_options("openai:http://h:1/v1#m", {"max_tokens": 1.5})


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_logs(tmp_path_factory.mktemp("opt_logs"), n=1, steps=2)[0]


@pytest.mark.parametrize("command", ["replay", "record"])
@pytest.mark.parametrize("item", ["read_timeout_s=abc", "max_tokens=1.5"])
def test_cli_mistyped_option_is_one_line_exit_2(command: str, item: str, log: Path, tmp_path: Path) -> None:
    spec = "openai:http://127.0.0.1:9/v1#m"      # nothing listens there: the option must fail first
    args = ([str(log), "--model", spec] if command == "replay" else ["--policy", spec]) + ["--model-option", item]
    res = run_owmm(command, *args, "-o", str(tmp_path / "out"))
    assert res.returncode == 2, res.stdout + res.stderr
    assert res.stderr.startswith("owmm: error: ") and res.stderr.count("\n") == 1, res.stderr
    assert item.split("=")[0] in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()


def test_record_passes_its_options_to_the_policy_model(tmp_path: Path) -> None:
    with ChatServer() as srv:
        res = run_owmm("record", "--policy", f"openai:{srv.url}#owmm-vlm", "--split", "test", "--scene-seed", "1",
                       "--episodes", "1", "--max-steps", "1", "--width", "64", "--height", "64",
                       "--model-option", "max_tokens=77", "--model-option", "seed=5",
                       "--model-option", "layout=interleaved", "-o", str(tmp_path / "rec"))
    assert srv.errors == [] and srv.requests, res.stderr
    body = srv.requests[0].body
    assert (body["max_tokens"], body["seed"]) == (77, 5)
    kinds = [p["type"] for p in body["messages"][0]["content"]]
    assert kinds.count("image_url") == 9 and kinds[1] == "image_url"     # interleaved: Image-1 right after its label
    assert (tmp_path / "rec" / "episodic.json").is_file()
    from owmm_logs.reader import EpisodeReader
    with EpisodeReader(next((tmp_path / "rec").glob("*.mcap"))) as log:
        request = log.step(0).request
    assert request is not None
    assert request["layout"] == "interleaved" and request["finish_reason"] == "stop"   # what was sent, logged
    assert request["decoding"]["max_tokens"] == 77


def test_answering_options_leave_out_how_an_answer_is_fetched() -> None:
    from owmm_logs.vlm import answering_options, recorded_model_options
    got = recorded_model_options("openai:http://h:1/v1#m", {"max_tokens": 64, "seed": 1, "retries": 3,
                                                           "read_timeout_s": 9, "max_inflight": 4})
    assert answering_options(got) == {"max_tokens": 64, "seed": 1}
    assert answering_options(recorded_model_options("hf:ckpt", {"dtype": "bfloat16", "max_new_tokens": 8})) == \
        {"dtype": "bfloat16", "max_new_tokens": 8}

"""Content layouts: chosen by what the server says it is, recorded with every answer."""

from __future__ import annotations

from contextlib import closing

import pytest

from owmm_logs.agent.prompt import LMDEPLOY_IMAGE_TOKEN
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import ModelRequest
from owmm_logs.vlm.openai_compat import layout_for
from tests.chat_server import ChatServer, make_prompt

FAST = {"retries": 0, "read_timeout_s": 2.0}


def _kinds(body: dict) -> list[str]:
    return [p["type"] for p in body["messages"][0]["content"]]


@pytest.mark.parametrize("owned_by, named", [(None, True), ("vllm", True), ("huggingface", False),
                                             ("lmdeploy", True), ("lmdeploy", False)])
def test_auto_layout_follows_the_server(owned_by: str | None, named: bool) -> None:
    prompt = make_prompt(3)
    with ChatServer(owned_by=owned_by) as srv:
        spec = f"openai:{srv.url}#owmm-vlm" if named else f"openai:{srv.url}"
        with closing(load_model(spec, **FAST)) as model:
            answers = [model.answer(ModelRequest(prompt, f"ep:{i}")) for i in range(2)]
        assert srv.errors == [] and srv.models_count == 1      # asked once, not per step
        body = srv.requests[0].body
    want = "placeholder" if owned_by == "lmdeploy" else "interleaved"
    assert [a.extra["layout"] for a in answers] == [want, want]
    content = body["messages"][0]["content"]
    if want == "placeholder":       # the authors' request: one text with a token per image, then the images
        assert _kinds(body) == ["text"] + ["image_url"] * 9
        assert content[0]["text"].count(LMDEPLOY_IMAGE_TOKEN) == 9
    else:                           # the standard parts, in the prompt's order (as the hf backend feeds them)
        assert _kinds(body) == ["text" if p["type"] == "text" else "image_url" for p in prompt.parts]
        assert all(LMDEPLOY_IMAGE_TOKEN not in p.get("text", "") for p in content)
    # the images in either layout are the prompt's, in its order
    assert srv.requests[0].image_sha256 == [prompt.images[p["image"]].sha256
                                            for p in prompt.parts if p["type"] == "image"]


def test_a_forced_layout_asks_nothing_and_keys_differ() -> None:
    with ChatServer(owned_by="lmdeploy") as srv:
        with closing(load_model(f"openai:{srv.url}#owmm-vlm", layout="interleaved", **FAST)) as forced, \
                closing(load_model(f"openai:{srv.url}#owmm-vlm", **FAST)) as auto:
            forced.answer(ModelRequest(make_prompt(), "ep:0"))
            assert srv.models_count == 0
            assert forced.decoding["content_layout"] == "interleaved" and auto.decoding["content_layout"] == "auto"
    assert layout_for("LMDeploy") == "placeholder" and layout_for(None) == layout_for("openai") == "interleaved"

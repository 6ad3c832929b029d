"""`hf:` loads the paper's model family (InternVL, transformers' native classes) and
Qwen2.5-VL — here without torchvision, where transformers cannot build their processors
itself — and LLaVA; each tiny random checkpoint, built offline, answers logged steps."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import ModelRequest
from owmm_logs.vlm.hf import HFModel
from replayers.replay import ReplayOptions, replay
from tests.chat_server import make_prompt
from tests.replay_support import lines, make_logs

FAMILIES = {"llava": ("build_tiny_llava", "LlavaProcessor"),
            "internvl": ("build_tiny_internvl", "InternVLProcessor"),
            "qwen2.5-vl": ("build_tiny_qwen25_vl", "Qwen2_5_VLProcessor")}
"""Each family: its builder in tests/hf_checkpoints.py (which imports torch, so it loads only
once a test runs) and the processor class transformers gives it."""


@pytest.fixture(scope="module", params=sorted(FAMILIES))
def family(request: pytest.FixtureRequest, transformers: ModuleType,
           tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    from tests import hf_checkpoints
    out = tmp_path_factory.mktemp(request.param.replace(".", ""))
    getattr(hf_checkpoints, FAMILIES[request.param][0])(out)
    return request.param, out


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_logs(tmp_path_factory.mktemp("hf_logs"), n=1, steps=2, size=64)[0]


def test_the_processor_is_the_checkpoints_own_class(family: tuple[str, Path], transformers: ModuleType) -> None:
    name, ckpt = family
    model = load_model(f"hf:{ckpt}", max_new_tokens=3, device="cpu")
    assert isinstance(model, HFModel)
    proc = model._processor
    assert any(c.__name__ == FAMILIES[name][1] for c in type(proc).__mro__)
    if importlib.util.find_spec("torchvision") is None and name != "llava":
        # the failure this fallback exists for: transformers' own loader cannot build it here
        with pytest.raises(Exception):  # noqa: B017 - whichever error a transformers release raises
            transformers.AutoProcessor.from_pretrained(ckpt)
    prompt = make_prompt(1)
    ans = model.answer(ModelRequest(prompt, "ep:0"))
    # all 9 images reached the model, each as the same run of the family's image tokens
    inputs = proc(text=model._chat_text(prompt), images=model._images(prompt, "ep:0"),
                  return_tensors="pt")
    image_tokens = int((inputs["input_ids"] == proc.image_token_id).sum())
    assert image_tokens >= 9 and image_tokens % 9 == 0
    assert ans.prompt_tokens == int(inputs["input_ids"].shape[1])
    assert ans.completion_tokens is not None and 1 <= ans.completion_tokens <= 3
    model.close()


def test_answers_a_logged_step(family: tuple[str, Path], log: Path, tmp_path: Path) -> None:
    name, ckpt = family
    result = replay([log], ReplayOptions(model=f"hf:{ckpt}", run_dir=tmp_path / "run", progress=False,
                                         model_options={"max_new_tokens": 4, "device": "cpu"}))
    recs = lines(tmp_path / "run" / "steps.jsonl")
    assert [r["status"] for r in recs] == ["ok", "ok"], [r["error"] for r in recs]
    assert all(r["answer"]["model"].startswith(f"hf:{ckpt.name}@") for r in recs)
    assert all(r["fingerprint"]["drift"] == [] for r in recs)       # the logged question, as logged
    # a random model runs to max_new_tokens: said so, as a server says it
    assert all(r["answer"]["layout"] == "interleaved" and r["answer"]["finish_reason"] in ("length", "stop")
               for r in recs)
    assert any(r["answer"]["finish_reason"] == "length" for r in recs)
    assert result.exit_code == 0

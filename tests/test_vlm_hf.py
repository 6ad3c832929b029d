"""The local Hugging Face backend, end to end on a tiny random LLaVA built here.

Nothing is downloaded: the test builds a byte-level tokenizer, a 32-pixel CLIP vision
tower and a two-layer Llama, saves them with `save_pretrained`, and loads the
directory through `load_model("hf:<dir>")` — the same path a real checkpoint takes.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import pytest

from owmm_logs.errors import ModelError
from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import ModelRequest
from owmm_logs.vlm.hf import HFModel, _processor_from_pieces
from tests.chat_server import make_prompt


@pytest.fixture(scope="module")
def checkpoint(transformers: ModuleType, tmp_path_factory: pytest.TempPathFactory) -> Path:
    # imports torch: here, once a test runs, not when the tests are collected
    from tests.hf_checkpoints import build_tiny_llava
    out = tmp_path_factory.mktemp("tiny-llava")
    build_tiny_llava(out)
    return out


def test_generate_end_to_end(checkpoint: Path) -> None:
    model = load_model(f"hf:{checkpoint}", max_new_tokens=6, device="cpu")
    assert isinstance(model, HFModel)
    assert model.model_id.startswith(f"hf:{checkpoint.name}@") and len(model.model_id.split("@")[1]) == 8
    assert model.decoding == {"do_sample": False, "max_new_tokens": 6}
    req = ModelRequest(make_prompt(0), "ep0:0")
    a, b = model.answer(req), model.answer(req)
    assert isinstance(a.text, str)
    assert a.text == b.text                                     # greedy: repeatable
    assert 1 <= (a.completion_tokens or 0) <= 6
    # the whole prompt went in: its text as bytes plus 9 images × 4 tokens (32 px / 16 px
    # patches + CLS) in place of the nine <image> placeholders
    text_bytes = len(model._chat_text(req.prompt).encode("utf-8")) - 9 * len("<image>")
    assert a.prompt_tokens == text_bytes + 9 * 4
    assert a.latency_s is not None and a.model_id == model.model_id
    other = model.answer(ModelRequest(make_prompt(1), "ep0:1"))
    assert other.prompt_tokens == a.prompt_tokens
    model.close()


def test_without_chat_template_and_from_pieces(checkpoint: Path, tmp_path: Path) -> None:
    import shutil
    bare = tmp_path / "bare"
    shutil.copytree(checkpoint, bare)
    (bare / "chat_template.jinja").unlink()
    cfg = json.loads((bare / "processor_config.json").read_text())
    cfg.pop("chat_template", None)
    (bare / "processor_config.json").write_text(json.dumps(cfg))
    model = load_model(f"hf:{bare}", max_new_tokens=2, device="cpu", name="tiny")
    assert isinstance(model, HFModel) and model.model_id == "hf:tiny"
    prompt = make_prompt(0)
    assert model._chat_text(prompt) == prompt.text          # plain text, <image> placeholders
    assert model.answer(ModelRequest(prompt, "ep0:0")).completion_tokens
    processor = _processor_from_pieces(str(checkpoint))     # the no-torchvision fallback
    assert type(processor).__name__ == "LlavaProcessor" and processor.chat_template


def test_bad_images_and_checkpoints(checkpoint: Path, tmp_path: Path) -> None:
    import dataclasses
    model = load_model(f"hf:{checkpoint}", max_new_tokens=2, device="cpu")
    prompt = make_prompt(0)
    broken = dataclasses.replace(prompt.images[0], data=b"not a png")
    bad = dataclasses.replace(prompt, images=(broken,) + prompt.images[1:])
    with pytest.raises(ModelError, match="ep0:4: image 1 does not decode"):
        model.answer(ModelRequest(bad, "ep0:4"))
    (tmp_path / "config.json").write_text('{"model_type": "not-a-model"}')
    with pytest.raises(ModelError):
        load_model(f"hf:{tmp_path}")


def test_an_unavailable_device_is_one_line_exit_2_before_loading(torch: ModuleType, checkpoint: Path,
                                                                 tmp_path: Path) -> None:
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA: the device is usable")
    from owmm_logs.errors import ModelSpecError
    from tests.conftest import run_owmm
    for device, words in (("cuda", "not available on this machine"), ("cuda:3", "not available"),
                          ("tpu-ish", "unknown device")):
        with pytest.raises(ModelSpecError, match=words):
            load_model(f"hf:{checkpoint}", device=device)
    logs = tmp_path / "logs"
    logs.mkdir()
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    write_synthetic_episode(logs / "e.mcap", SyntheticSpec(episode_id="e", seed=1, steps=2, width=32, height=32))
    r = run_owmm("replay", str(logs), "--model", f"hf:{checkpoint}", "--model-option", "device=cuda",
                 "-o", str(tmp_path / "run"), "--no-progress")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "device 'cuda' is not available" in r.stderr
    assert not (tmp_path / "run" / "summary.json").exists()


def test_a_cuda_index_beyond_the_machine_s_devices_is_refused(torch: ModuleType,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    from owmm_logs.errors import ModelSpecError
    from owmm_logs.vlm.hf import _usable_device
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)       # a machine with one GPU
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert _usable_device(torch, "cuda:0") == "cuda:0" and _usable_device(torch, "cpu") == "cpu"
    with pytest.raises(ModelSpecError, match=r"'cuda:3' does not exist \(1 CUDA device"):
        _usable_device(torch, "cuda:3")

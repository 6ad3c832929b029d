"""The local Hugging Face backend, end to end on a tiny random LLaVA built here.

Nothing is downloaded: the test builds a byte-level tokenizer, a 32-pixel CLIP vision
tower and a two-layer Llama, saves them with `save_pretrained`, and loads the
directory through `load_model("hf:<dir>")` — the same path a real checkpoint takes.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")
pytest.importorskip("PIL")

from owmm_logs.errors import ModelError  # noqa: E402
from owmm_logs.vlm import load_model  # noqa: E402
from owmm_logs.vlm.base import ModelRequest  # noqa: E402
from owmm_logs.vlm.hf import _processor_from_pieces  # noqa: E402
from tests.chat_server import make_prompt  # noqa: E402

CHAT_TEMPLATE = (
    "{% for m in messages %}{{ m['role'] }}: {% for c in m['content'] %}"
    "{% if c['type'] == 'image' %}<image>{% elif c['type'] == 'text' %}{{ c['text'] }}{% endif %}"
    "{% endfor %}{{ '\\n' }}{% endfor %}{% if add_generation_prompt %}assistant: {% endif %}"
)


def build_tiny_llava(out: Path) -> None:
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers
    from transformers import (CLIPVisionConfig, LlamaConfig, LlavaConfig, LlavaForConditionalGeneration,
                              LlavaProcessor, PreTrainedTokenizerFast)
    try:   # transformers 5: the PIL backend needs no torchvision
        from transformers.models.clip.image_processing_pil_clip import CLIPImageProcessorPil
    except ImportError:   # transformers 4: the slow processor is the PIL one
        from transformers import CLIPImageProcessor as CLIPImageProcessorPil

    specials = ["<pad>", "<s>", "</s>", "<image>"]
    vocab = {t: i for i, t in enumerate(specials + sorted(pre_tokenizers.ByteLevel.alphabet()))}
    tok = Tokenizer(models.BPE(vocab=vocab, merges=[]))      # byte level: any text encodes
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    tok.add_special_tokens(specials)
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=tok, pad_token="<pad>", bos_token="<s>",
                                        eos_token="</s>", extra_special_tokens={"image_token": "<image>"})
    image_processor = CLIPImageProcessorPil(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32})
    processor = LlavaProcessor(image_processor=image_processor, tokenizer=tokenizer, patch_size=16,
                               vision_feature_select_strategy="default", num_additional_image_tokens=1,
                               chat_template=CHAT_TEMPLATE, image_token="<image>")
    config = LlavaConfig(
        vision_config=CLIPVisionConfig(hidden_size=16, intermediate_size=32, num_hidden_layers=1,
                                       num_attention_heads=2, image_size=32, patch_size=16, projection_dim=16),
        text_config=LlamaConfig(vocab_size=len(tokenizer), hidden_size=32, intermediate_size=64,
                                num_hidden_layers=2, num_attention_heads=4, num_key_value_heads=2,
                                max_position_embeddings=8192, pad_token_id=0, bos_token_id=1, eos_token_id=2),
        image_token_index=tokenizer.convert_tokens_to_ids("<image>"),
        vision_feature_layer=-1, vision_feature_select_strategy="default")
    torch.manual_seed(0)
    model = LlavaForConditionalGeneration(config).eval()
    model.generation_config.pad_token_id = 0
    model.generation_config.eos_token_id = 2
    model.save_pretrained(out)
    processor.save_pretrained(out)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny-llava")
    build_tiny_llava(out)
    return out


def test_generate_end_to_end(checkpoint: Path) -> None:
    model = load_model(f"hf:{checkpoint}", max_new_tokens=6, device="cpu")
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
    assert model.model_id == "hf:tiny"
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

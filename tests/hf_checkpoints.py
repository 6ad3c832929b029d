"""Tiny random checkpoints of the model families `hf:` loads, built offline for tests.

Each is saved with `save_pretrained` as a real checkpoint is (config, safetensors weights,
processor config, tokenizer, chat template), so `load_model("hf:DIR")` takes the path a
downloaded checkpoint takes. The processors are saved through `without_video` because
constructing the stock classes needs torchvision; what is written is the stock class's
(`processor_class` names it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from tokenizers import Tokenizer, decoders, models, pre_tokenizers
from transformers import PreTrainedTokenizerFast

# images render as each family's own image token (IMG is replaced per family)
TEMPLATE = ("{% for m in messages %}{{ m['role'] }}: {% for c in m['content'] %}"
            "{% if c['type'] == 'image' %}IMG{% elif c['type'] == 'text' %}{{ c['text'] }}{% endif %}"
            "{% endfor %}{{ '\\n' }}{% endfor %}{% if add_generation_prompt %}assistant: {% endif %}")


def tokenizer(specials: list[str], named: dict[str, str]) -> Any:
    """A byte-level tokenizer (any text encodes) with the model family's named special tokens."""
    vocab = {t: i for i, t in enumerate(specials + sorted(pre_tokenizers.ByteLevel.alphabet()))}
    tok = Tokenizer(models.BPE(vocab=vocab, merges=[]))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    tok.add_special_tokens(specials)
    return PreTrainedTokenizerFast(tokenizer_object=tok, pad_token="<pad>", bos_token="<s>", eos_token="</s>",
                                   extra_special_tokens=named)


def _save(model_cls: Any, cfg: Any, proc: Any, out: Path) -> None:
    """A seeded random model of `cfg` (pad 0, eos 2) and its processor, saved as a checkpoint."""
    torch.manual_seed(0)
    m = model_cls(cfg).eval()
    m.generation_config.pad_token_id = 0
    m.generation_config.eos_token_id = 2
    m.save_pretrained(out)
    proc.save_pretrained(out)


def build_tiny_llava(out: Path) -> None:
    """LLaVA: a 32-pixel CLIP vision tower and a two-layer Llama; `<image>` per image."""
    import transformers
    from transformers import (
        CLIPVisionConfig,
        LlamaConfig,
        LlavaConfig,
        LlavaForConditionalGeneration,
        LlavaProcessor,
    )
    # transformers 5: the PIL image processor, which needs no torchvision; 4: the slow one is PIL's
    image_processor_cls = getattr(transformers, "CLIPImageProcessorPil", None) or transformers.CLIPImageProcessor
    tk = tokenizer(["<pad>", "<s>", "</s>", "<image>"], {"image_token": "<image>"})
    ip = image_processor_cls(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32})
    proc = LlavaProcessor(image_processor=ip, tokenizer=tk, patch_size=16, vision_feature_select_strategy="default",
                          num_additional_image_tokens=1, chat_template=TEMPLATE.replace("IMG", "<image>"),
                          image_token="<image>")
    cfg = LlavaConfig(
        vision_config=CLIPVisionConfig(hidden_size=16, intermediate_size=32, num_hidden_layers=1,
                                       num_attention_heads=2, image_size=32, patch_size=16, projection_dim=16),
        text_config=LlamaConfig(vocab_size=len(tk), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                                num_attention_heads=4, num_key_value_heads=2, max_position_embeddings=8192,
                                pad_token_id=0, bos_token_id=1, eos_token_id=2),
        image_token_index=tk.convert_tokens_to_ids("<image>"), vision_feature_layer=-1,
        vision_feature_select_strategy="default")
    _save(LlavaForConditionalGeneration, cfg, proc, out)


def build_tiny_internvl(out: Path) -> None:
    """InternVL (the paper's family) through transformers' native classes: a 28-pixel
    InternViT, one Qwen2 layer, one context token per image."""
    from transformers import (
        GotOcr2ImageProcessorPil,
        InternVLConfig,
        InternVLForConditionalGeneration,
        InternVLProcessor,
        InternVLVisionConfig,
        Qwen2Config,
    )

    from owmm_logs.vlm.hf import without_video
    named = {"start_image_token": "<img>", "end_image_token": "</img>", "context_image_token": "<IMG_CONTEXT>",
             "video_token": "<video>"}
    tk = tokenizer(["<pad>", "<s>", "</s>", *named.values()], named)
    ip = GotOcr2ImageProcessorPil(size={"height": 28, "width": 28}, crop_to_patches=False)
    proc = without_video(InternVLProcessor)(image_processor=ip, tokenizer=tk, image_seq_length=1,
                             chat_template=TEMPLATE.replace("IMG", "<IMG_CONTEXT>"))
    cfg = InternVLConfig(vision_config=InternVLVisionConfig(hidden_size=16, num_hidden_layers=1, num_attention_heads=2,
                                                            intermediate_size=32, image_size=28, patch_size=14),
                         text_config=Qwen2Config(vocab_size=len(tk), hidden_size=32, intermediate_size=64,
                                                 num_hidden_layers=1, num_attention_heads=4, num_key_value_heads=2,
                                                 max_position_embeddings=4096),
                         image_token_id=tk.convert_tokens_to_ids("<IMG_CONTEXT>"), image_seq_length=1)
    _save(InternVLForConditionalGeneration, cfg, proc, out)


def build_tiny_qwen25_vl(out: Path) -> None:
    """Qwen2.5-VL: a one-block vision tower with windowed attention, one Qwen2 layer with
    M-RoPE; 28² pixels per image (one merged token)."""
    from transformers import (
        Qwen2_5_VLConfig,
        Qwen2_5_VLForConditionalGeneration,
        Qwen2_5_VLProcessor,
        Qwen2VLImageProcessorPil,
    )

    from owmm_logs.vlm.hf import without_video
    named = {"image_token": "<|image_pad|>", "video_token": "<|video_pad|>"}
    specials = ["<pad>", "<s>", "</s>", "<|vision_start|>", "<|vision_end|>", *named.values()]
    tk = tokenizer(specials, named)
    ip = Qwen2VLImageProcessorPil(min_pixels=28 * 28, max_pixels=28 * 28, patch_size=14, merge_size=2,
                                  temporal_patch_size=2)
    proc = without_video(Qwen2_5_VLProcessor)(image_processor=ip, tokenizer=tk,
                             chat_template=TEMPLATE.replace("IMG", "<|vision_start|><|image_pad|><|vision_end|>"))
    ids = {t: tk.convert_tokens_to_ids(t) for t in specials}
    cfg = Qwen2_5_VLConfig(
        vision_config={"depth": 1, "hidden_size": 16, "intermediate_size": 32, "num_heads": 2, "out_hidden_size": 32,
                       "patch_size": 14, "spatial_merge_size": 2, "temporal_patch_size": 2, "window_size": 28,
                       "fullatt_block_indexes": [0]},
        text_config={"vocab_size": len(tk), "hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1,
                     "num_attention_heads": 4, "num_key_value_heads": 2, "max_position_embeddings": 4096,
                     "rope_parameters": {"rope_type": "default", "mrope_section": [2, 1, 1], "rope_theta": 10000.0},
                     "bos_token_id": 1, "eos_token_id": 2, "pad_token_id": 0},
        image_token_id=ids["<|image_pad|>"], video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"], vision_end_token_id=ids["<|vision_end|>"])
    _save(Qwen2_5_VLForConditionalGeneration, cfg, proc, out)

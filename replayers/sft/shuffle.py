"""Per-sample scene-frame shuffling for training sets, as the authors' annotation code does.

Each training sample sees the episode's 8 scene frames in an order of its own, so that a
model cannot learn "the source frame is Image-3 in this episode". The ego view stays last
(Image-9). The ground-truth frame index, and every "Image-N" the robot history and the
answer's reasoning and summarization mention, follow their frame. The order is drawn from
the seed and the sample id alone: the same seed gives the same dataset. Evaluation sets
keep the logged order (samples.jsonl always does, so `owmm replay --dataset` still matches
the logged request fingerprints).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, replace

import numpy as np

from owmm_logs.agent.prompt import build_prompt
from owmm_logs.agent.types import GroundTruth, Prompt, PromptImage
from owmm_logs.vlm.oracle import OracleModel

_IMAGE_REF = re.compile(r"\bImage-(\d+)\b")
_ORACLE = OracleModel()


@dataclass(frozen=True)
class ShuffledSample:
    images: tuple[PromptImage, ...]
    sizes: tuple[tuple[int, int], ...]
    text: str
    answer: str
    ground_truth: GroundTruth


def frame_order(seed: int, sample_id: str, n: int) -> list[int]:
    """The new position (0-based) of each scene frame, drawn from the seed and the sample id."""
    digest = hashlib.sha256(sample_id.encode("utf-8")).digest()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int.from_bytes(digest[:8], "little")]))
    return [int(v) for v in rng.permutation(n)]


def _remap(text: str, new_index: dict[int, int]) -> str:
    return _IMAGE_REF.sub(lambda m: f"Image-{new_index.get(int(m.group(1)), int(m.group(1)))}", text)


def shuffle_sample(prompt: Prompt, sizes: tuple[tuple[int, int], ...], gt: GroundTruth, seed: int,
                   sample_id: str) -> ShuffledSample:
    """The sample with its scene frames in the order `frame_order` draws (the ego view last),
    its prompt rebuilt from them and the remapped history."""
    images = prompt.images
    n = sum(1 for img in images if img.role == "scene")
    order = frame_order(seed, sample_id, n)             # old position → new position
    new_index = {old + 1: new + 1 for old, new in enumerate(order)}
    new_images: list[PromptImage | None] = [None] * n
    new_sizes: list[tuple[int, int] | None] = [None] * n
    for old, new in enumerate(order):
        new_images[new] = replace(images[old], index=new + 1)
        new_sizes[new] = sizes[old]
    rebuilt = build_prompt(prompt.task, new_images, images[n], _remap(prompt.history, new_index))  # type: ignore[arg-type]
    extra = dict(gt.extra)
    for key in ("reasoning", "summarization"):
        if isinstance(extra.get(key), str):
            extra[key] = _remap(extra[key], new_index)
    frame = new_index.get(int(gt.frame), gt.frame) if gt.frame is not None else None
    new_gt = replace(gt, frame=frame, extra=extra)
    return ShuffledSample(rebuilt.images, tuple(new_sizes) + tuple(sizes[n:]), rebuilt.text,  # type: ignore[arg-type]
                          _ORACLE.text_for(new_gt, sample_id), new_gt)

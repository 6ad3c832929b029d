"""Per-sample scene-frame shuffling, as the authors' annotation code does (every split).

Each sample sees the episode's 8 scene frames in an order of its own, so that a model
cannot learn "the source frame is Image-3 in this episode". The ego view stays last
(Image-9). The ground-truth frame index, and every "Image-N" the robot history and the
answer's reasoning and summarization mention, follow their frame. The order is drawn from
the seed and the sample id alone: the same seed gives the same dataset.

A shuffled sample is a question of its own, and samples.jsonl says so: its request record
names the images in the shuffled order with the remapped history and *that* question's
input fingerprint (the logged one kept as ``logged_input_fingerprint``), its ground truth
and logged action name frames by their new numbers, and ``scene_order`` lists the
episode's frame index shown as Image-1, Image-2, … — so that `owmm replay --dataset`
rebuilds exactly the question training sees, and finds it undrifted.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from owmm_logs.agent.prompt import build_prompt, is_arm_workspace_version
from owmm_logs.agent.records import image_ref
from owmm_logs.agent.types import GroundTruth, Prompt, PromptImage
from owmm_logs.digest import request_key
from owmm_logs.vlm.oracle import OracleModel

_IMAGE_REF = re.compile(r"\bImage-(\d+)\b")
_ORACLE = OracleModel()


@dataclass(frozen=True)
class ShuffledSample:
    prompt: Prompt                          # the question, rebuilt in the new order
    sizes: tuple[tuple[int, int], ...]
    answer: str
    ground_truth: GroundTruth
    scene_order: tuple[int, ...]            # the logged frame index shown as Image-1, Image-2, …
    new_index: dict[int, int]               # logged frame index → its new one

    @property
    def images(self) -> tuple[PromptImage, ...]:
        return self.prompt.images

    @property
    def text(self) -> str:
        return self.prompt.text

    def request(self, logged: Mapping[str, Any]) -> dict[str, Any]:
        """The logged request record (without its parts) as this question's: images in the
        new order, the remapped history, this question's fingerprint (and request key)."""
        out = {k: v for k, v in logged.items() if k != "parts"}
        fp = self.prompt.fingerprint
        out.update({"images": [image_ref(img) for img in self.prompt.images], "history": self.prompt.history,
                    "input_fingerprint": fp, "logged_input_fingerprint": logged.get("input_fingerprint")})
        if "request_key" in out:
            model, decoding = logged.get("model"), logged.get("decoding")
            out["request_key"] = (request_key(fp, model, decoding)
                                  if isinstance(model, str) and isinstance(decoding, dict) else None)
        return out

    def action(self, logged: Mapping[str, Any] | None) -> dict[str, Any] | None:
        """The logged action record with its frame and its texts' Image-N remapped."""
        if not isinstance(logged, Mapping):
            return None if logged is None else logged
        out = dict(logged)
        frame = out.get("frame")
        if isinstance(frame, int) and not isinstance(frame, bool):
            out["frame"] = self.new_index.get(frame, frame)
        for key in ("reasoning", "summarization"):
            if isinstance(out.get(key), str):
                out[key] = remap(out[key], self.new_index)
        return out


def frame_order(seed: int, sample_id: str, n: int) -> list[int]:
    """The new position (0-based) of each scene frame, drawn from the seed and the sample id."""
    digest = hashlib.sha256(sample_id.encode("utf-8")).digest()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int.from_bytes(digest[:8], "little")]))
    return [int(v) for v in rng.permutation(n)]


def remap(text: str, new_index: Mapping[int, int]) -> str:
    """`text` with every ``Image-N`` renumbered by `new_index` (others kept)."""
    return _IMAGE_REF.sub(lambda m: f"Image-{new_index.get(int(m.group(1)), int(m.group(1)))}", text)


def shuffle_sample(prompt: Prompt, sizes: tuple[tuple[int, int], ...], gt: GroundTruth, seed: int,
                   sample_id: str, box_format: str = "xyxy") -> ShuffledSample:
    """The sample with its scene frames in the order `frame_order` draws (the ego view last),
    its prompt rebuilt from them and the remapped history, and its label (box in
    `box_format`) and ground truth naming frames by their new numbers."""
    images = prompt.images
    n = sum(1 for img in images if img.role == "scene")
    order = frame_order(seed, sample_id, n)             # old position → new position
    new_index = {images[old].index: new + 1 for old, new in enumerate(order)}
    by_new = sorted(range(n), key=lambda old: order[old])   # the old positions, in their new order
    new_images = [replace(images[old], index=new + 1) for new, old in enumerate(by_new)]
    new_sizes = [sizes[old] for old in by_new]
    rebuilt = build_prompt(prompt.task, new_images, images[n], remap(prompt.history, new_index),
                           arm_workspace=is_arm_workspace_version(prompt.version))
    extra = dict(gt.extra)
    for key in ("reasoning", "summarization"):
        if isinstance(extra.get(key), str):
            extra[key] = remap(extra[key], new_index)
    frame = new_index.get(int(gt.frame), gt.frame) if gt.frame is not None else None
    new_gt = replace(gt, frame=frame, extra=extra)
    scene_order = tuple(images[old].index for old in sorted(range(n), key=lambda o: order[o]))
    return ShuffledSample(rebuilt, tuple(new_sizes) + tuple(sizes[n:]),
                          _ORACLE.text_for(new_gt, sample_id, box_format=box_format), new_gt, scene_order,
                          new_index)

"""Affordance grounders of the paper's modular baselines: RoboPoint and PIVOT.

Both answer "where" on one image — the robot's current view — for an instruction that
names one thing (the appendix's task redefinition, `modular.grounding_instruction`), and
both give a point; the modular model turns it into the contract's box centred on it, so
a point is scored with the same grounding rule as a box (point = box centre).

* **RoboPoint** (a LLaVA fine-tune) answers points ``[(x, y), ...]`` in 0–1 image
  coordinates, as its published prompt asks; the point used is their mean.
* **PIVOT** (iterative visual prompting) asks a VLM to choose among numbered candidate
  arrows drawn on the image (OpenCV), refits a Gaussian to the chosen ones and samples
  again: `n_iters` rounds, `n_samples_init` then `n_samples_opt` candidates, the first
  drawn from a Gaussian of mean (256, 256) and std (100, 100) on a 512×512 view (scaled
  to the view's size) — the appendix's parameters. The VLM answers
  ``{"points": [i, ...]}``; the point used is the mean of the last choice made.
  Sampling is seeded by the step id, so a replay asks the same candidates again.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from owmm_logs.agent.prompt import fingerprint_of
from owmm_logs.agent.types import Prompt, PromptImage
from owmm_logs.errors import ModelError
from owmm_logs.vlm.base import Model, ModelRequest

GROUNDING_VERSION = "owmm-grounding/1"

# RoboPoint's published answer-format suffix.
ROBOPOINT_SUFFIX = ("Your answer should be formatted as a list of tuples, i.e. [(x1, y1), (x2, y2), ...], where "
                    "each tuple contains the x and y coordinates of a point satisfying the conditions above. The "
                    "coordinates should be between 0 and 1, indicating the normalized pixel locations of the points "
                    "in the image.")
PIVOT_PROMPT = ("The image is the robot's current view. Numbered arrows start at the robot and end at candidate "
                "points, each marked with its number in a circle. {instruction} Which arrows end closest to the "
                "place the instruction means? Think step by step, then give the numbers of the best arrows at the "
                "end in this JSON format: {{\"points\": []}}")


@dataclass(frozen=True)
class PivotParams:
    """The appendix's PIVOT parameters, on a 512×512 view."""
    n_samples_init: int = 10
    n_samples_opt: int = 6
    n_iters: int = 2
    mean: tuple[float, float] = (256.0, 256.0)
    std: tuple[float, float] = (100.0, 100.0)
    reference_size: int = 512

    def to_json(self) -> dict[str, Any]:
        return {"n_samples_init": self.n_samples_init, "n_samples_opt": self.n_samples_opt, "n_iters": self.n_iters,
                "mean": list(self.mean), "std": list(self.std)}


def single_image_prompt(text: str, image: PromptImage, image_first: bool = True) -> Prompt:
    """A one-image prompt (image, then text: LLaVA's order)."""
    img = PromptImage(image.data, image.format, image.role, 1, image.topic, image.stamp_ns)
    parts = ({"type": "image", "image": 0}, {"type": "text", "text": text}) if image_first else \
        ({"type": "text", "text": text}, {"type": "image", "image": 0})
    return Prompt(version=GROUNDING_VERSION, task=text, history="", parts=parts, images=(img,),
                  fingerprint=fingerprint_of(GROUNDING_VERSION, parts, (img,)))


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)"
_TUPLE = re.compile(rf"\(\s*({_NUM})\s*,\s*({_NUM})\s*\)|\[\s*({_NUM})\s*,\s*({_NUM})\s*\]")


def parse_points(text: str) -> list[tuple[float, float]]:
    """RoboPoint's ``[(x, y), ...]`` (brackets accepted too), keeping points in 0–1."""
    out = []
    for m in _TUPLE.finditer(text or ""):
        x, y = (float(m.group(1)), float(m.group(2))) if m.group(1) is not None else \
            (float(m.group(3)), float(m.group(4)))
        if 0.0 <= x <= 1.0 and 0.0 <= y <= 1.0:
            out.append((x, y))
    return out


def parse_choice(text: str, n: int) -> list[int]:
    """PIVOT's ``{"points": [i, ...]}`` (the last such object), 1-based numbers ≤ `n`."""
    found: list[Any] = []
    for m in re.finditer(r"\{[^{}]*\"points\"\s*:\s*\[[^\]]*\][^{}]*\}", text or ""):
        try:
            found = json.loads(m.group(0)).get("points") or []
        except (ValueError, AttributeError):
            continue
    out = []
    for v in found if isinstance(found, list) else []:
        if isinstance(v, (int, float, str)) and str(v).strip().isdigit() and 1 <= int(str(v).strip()) <= n:
            if int(str(v).strip()) not in out:
                out.append(int(str(v).strip()))
    return out


def ask_robopoint(model: Model, instruction: str, image: PromptImage, step_id: str) -> tuple[tuple[float, float] | None, dict[str, Any]]:
    """(the point in 0–1 image coordinates or None, what RoboPoint answered and its latency)."""
    answer = model.answer(ModelRequest(single_image_prompt(f"{instruction} {ROBOPOINT_SUFFIX}", image),
                                       f"{step_id}:robopoint"))
    points = parse_points(answer.text)
    info = {"text": answer.text, "points": [list(p) for p in points], "latency_s": answer.latency_s}
    if not points:
        return None, info
    return (float(np.mean([p[0] for p in points])), float(np.mean([p[1] for p in points]))), info


def _decode(image: PromptImage) -> np.ndarray:
    arr = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)
    if arr is None:
        raise ModelError("pivot: the current view does not decode as an image")
    return arr


def draw_candidates(view: np.ndarray, points: np.ndarray) -> bytes:
    """The view with a numbered arrow from the robot (bottom centre) to each candidate, as PNG."""
    out = view.copy()
    h, w = out.shape[:2]
    start = (w // 2, h - 1)
    scale = max(h, w) / 512.0
    radius = max(6, int(round(12 * scale)))
    for i, (x, y) in enumerate(points, start=1):
        end = (int(round(x)), int(round(y)))
        cv2.arrowedLine(out, start, end, (0, 0, 255), max(1, int(round(2 * scale))), cv2.LINE_AA, tipLength=0.05)
        cv2.circle(out, end, radius, (255, 255, 255), -1, cv2.LINE_AA)
        cv2.circle(out, end, radius, (0, 0, 255), max(1, int(round(scale))), cv2.LINE_AA)
        label = str(i)
        font = 0.4 * scale * (1.0 if len(label) == 1 else 0.8)
        (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, font, 1)
        cv2.putText(out, label, (end[0] - tw // 2, end[1] + th // 2), cv2.FONT_HERSHEY_SIMPLEX, font,
                    (0, 0, 0), max(1, int(round(scale))), cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", out)
    if not ok:
        raise ModelError("pivot: cannot encode the annotated view")
    return buf.tobytes()


def _rng(step_id: str) -> np.random.Generator:
    return np.random.default_rng(int.from_bytes(hashlib.sha256(step_id.encode()).digest()[:8], "big"))


def ask_pivot(model: Model, instruction: str, image: PromptImage, step_id: str,
              params: PivotParams = PivotParams()) -> tuple[tuple[float, float] | None, dict[str, Any]]:
    """Run PIVOT's loop: (the point in 0–1 image coordinates or None, each round's
    candidates in pixels, choice and answer, and their latency together)."""
    view = _decode(image)
    h, w = view.shape[:2]
    sx, sy = w / params.reference_size, h / params.reference_size
    mean = np.array([params.mean[0] * sx, params.mean[1] * sy])
    std = np.array([params.std[0] * sx, params.std[1] * sy])
    rng = _rng(step_id)
    rounds: list[dict[str, Any]] = []
    latencies: list[float | None] = []
    chosen_pts: np.ndarray | None = None
    for it in range(params.n_iters):
        n = params.n_samples_init if it == 0 else params.n_samples_opt
        pts = rng.normal(mean, std, size=(n, 2))
        pts[:, 0] = np.clip(pts[:, 0], 0, w - 1)
        pts[:, 1] = np.clip(pts[:, 1], 0, h - 1)
        annotated = PromptImage(draw_candidates(view, pts), "png", "ego", 1, image.topic, image.stamp_ns)
        answer = model.answer(ModelRequest(single_image_prompt(PIVOT_PROMPT.format(instruction=instruction),
                                                               annotated, image_first=False),
                                           f"{step_id}:pivot{it}"))
        choice = parse_choice(answer.text, n)
        latencies.append(answer.latency_s)
        rounds.append({"candidates": [[round(float(x), 2), round(float(y), 2)] for x, y in pts],
                       "chosen": choice, "text": answer.text})
        if not choice:
            break
        chosen_pts = pts[[i - 1 for i in choice]]
        mean = chosen_pts.mean(axis=0)
        # a single choice has no spread: keep a floor so that the next round still searches
        std = np.maximum(chosen_pts.std(axis=0), np.array([10.0 * sx, 10.0 * sy]))
    # the grounder's time is the rounds' together (None where a round measured none)
    measured = [s for s in latencies if s is not None]
    info = {"rounds": rounds, "latency_s": float(sum(measured)) if len(measured) == len(latencies) else None}
    if chosen_pts is None:          # no round chose anything
        return None, info
    final = chosen_pts.mean(axis=0)
    return (float(final[0] / w), float(final[1] / h)), info

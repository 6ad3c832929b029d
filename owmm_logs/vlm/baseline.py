"""Trivial baselines: the floor any benchmark report should print next to a model.

* ``baseline:center`` — the right action and, for a search, the right frame (both read from
  the step's ground truth, as the oracle does), but always the centre box
  ``[[480, 480, 520, 520]]``. On a faithful benchmark it scores perfectly on decision-making
  and retrieval and poorly on grounding: whatever grounding it earns is what the data gives
  away for free.
* ``baseline:random?seed=N`` — a random valid answer: one of the four actions, a random
  frame among the prompt's scene frames, a random box. It needs no ground truth. Its draws
  depend only on the seed and the step id, so any worker order gives the same answers.
* ``baseline:random-frame?seed=N`` — the right action; for a search a frame drawn
  uniformly among the prompt's scene frames (seeded by the seed and the step id), else
  the centre box: the retrieval floor.
* ``baseline:blob`` — an image-only heuristic: the right action, the box of the largest
  connected region of the most saturated colour in the current (ego) view, nothing else
  looked at (`blob_box`); a search answers frame 1.
* ``baseline:colour-word`` — reads the task and looks for a colour: the right action, the box
  of the largest region of the colour word the task gives the thing the action is about (the
  object for a pick or a navigation, the goal for a place), else of the task's first colour
  word (a receptacle's: "the green ottoman"; `colour_word_box`), the centre box where the
  task names no colour; a search answers the scene frame holding the most of that colour. On
  scenes whose names are colours it grounds well; on scenes that need the picture it must not.
* ``baseline:constant?fit=DIR`` — fitted on an exported train set (`floor_fit`): the right
  action, the train set's best constant point per box action as a 20-unit box, its most
  frequent frame for a search.
* ``baseline:history?fit=DIR`` — fitted likewise, blind to everything but the prompt's
  history text: the train set's most frequent action after that exact history (unseen:
  the most frequent overall), with the constant box or frame. It needs no ground truth.

Answers are written in the paper's JSON format (`agent.parse.format_answer`), so they go
through the same parser as a real model's.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable
from typing import Any

import numpy as np

from owmm_logs.agent.types import GroundTruth
from owmm_logs.contract import ACTIONS
from owmm_logs.errors import ModelError
from owmm_logs.vlm.base import ModelAnswer, ModelRequest
from owmm_logs.vlm.oracle import OracleModel

CENTER_BOX = (480.0, 480.0, 520.0, 520.0)
"""The centre baseline's box: 40 units wide, at the image centre."""
RANDOM_MIN_SIDE = 20.0
"""The random baseline's boxes are at least this wide and tall (0–1000 units)."""


class CenterBaseline(OracleModel):
    """`Model` answering the ground truth's action and frame with the centre box."""

    @property
    def model_id(self) -> str:
        return "baseline:center"

    def answer_for(self, gt: GroundTruth) -> GroundTruth:
        box = None if gt.action == "search_scene_frame" else CENTER_BOX
        return GroundTruth(gt.action, box=box, frame=gt.frame, extra={"reasoning": "baseline"})

    def __repr__(self) -> str:
        return "CenterBaseline()"


def _step_rng(seed: int, step_id: str) -> np.random.Generator:
    digest = hashlib.sha256(step_id.encode("utf-8")).digest()
    return np.random.default_rng(np.random.SeedSequence([seed, int.from_bytes(digest[:8], "little")]))


def _scene_frames(request: ModelRequest) -> int:
    return sum(1 for img in request.prompt.images if img.role == "scene") or 1


def _reply(model: OracleModel, out: GroundTruth, request: ModelRequest) -> ModelAnswer:
    """`out` as the answer text, its box in the convention the answer is parsed in (the
    model's ``box_format`` option, else the request's), as the oracle writes it."""
    from owmm_logs.vlm.base import model_box_format
    fmt = model_box_format(model) or getattr(request, "box_format", None)
    return ModelAnswer(text=model.text_for(out, request.step_id, box_format=fmt), model_id=model.model_id,
                       latency_s=None)


def _ground_truth(model: OracleModel, request: ModelRequest) -> GroundTruth:
    gt = request.ground_truth
    if gt is None:
        raise ModelError(f"{model.model_id}: step {request.step_id} has no ground truth to answer from")
    return gt


class RandomFrameBaseline(OracleModel):
    """`Model` answering the right action: a uniformly random frame for a search, the
    centre box otherwise."""

    def __init__(self, seed: int = 0) -> None:
        super().__init__()
        self.seed = int(seed)

    @property
    def model_id(self) -> str:
        return f"baseline:random-frame?seed={self.seed}"

    @property
    def decoding(self) -> dict[str, Any]:
        return {"seed": self.seed}

    def answer(self, request: ModelRequest) -> ModelAnswer:
        gt = _ground_truth(self, request)
        if gt.action == "search_scene_frame":
            frame = int(_step_rng(self.seed, request.step_id).integers(1, _scene_frames(request) + 1))
            out = GroundTruth(gt.action, frame=frame, extra={"reasoning": "baseline"})
        else:
            out = GroundTruth(gt.action, box=CENTER_BOX, extra={"reasoning": "baseline"})
        return _reply(self, out, request)

    def __repr__(self) -> str:
        return f"RandomFrameBaseline(seed={self.seed})"


BLOB_MIN_SATURATION = 80
"""`blob_box` looks at pixels at least this saturated (0–255) and in the top decile."""
BLOB_HUE_BINS = 12
BLOB_MIN_SIDE = 20.0


def blob_box(data: bytes) -> tuple[float, float, float, float]:
    """The image-only heuristic's box (xyxy, 0–1000) for an encoded image: among the
    pixels of saturation ≥ max(`BLOB_MIN_SATURATION`, the image's 90th percentile), the
    hue bin (of `BLOB_HUE_BINS`) holding the most of them is the most saturated colour;
    the bounding box of its largest 8-connected region (ties: the first label) is the
    answer, widened to at least `BLOB_MIN_SIDE` units. An image that does not decode,
    or has no saturated pixel, gets the centre box."""
    hsv = _decode_hsv(data)
    if hsv is None:
        return CENTER_BOX
    sat = hsv[:, :, 1]
    mask = sat >= max(BLOB_MIN_SATURATION, float(np.percentile(sat, 90)))
    if not mask.any():
        return CENTER_BOX
    bins = (hsv[:, :, 0].astype(np.int32) * BLOB_HUE_BINS) // 180          # OpenCV hue is 0–179
    counts = np.bincount(bins[mask], minlength=BLOB_HUE_BINS)
    return _largest_region_box(mask & (bins == int(np.argmax(counts))))


def _decode_hsv(data: bytes) -> np.ndarray | None:
    """An encoded image as HSV (OpenCV's ranges), or None when it does not decode."""
    import cv2
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) if data else None
    if img is None or img.size == 0:
        return None
    return cv2.cvtColor(img, cv2.COLOR_BGR2HSV)


def _largest_region_box(mask: np.ndarray) -> tuple[float, float, float, float]:
    """The box (xyxy, 0–1000) of `mask`'s largest 8-connected region (ties: the first label),
    widened to at least `BLOB_MIN_SIDE`; the centre box when the mask is empty."""
    import cv2
    h, w = mask.shape
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n < 2:
        return CENTER_BOX
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, bw, bh = (int(v) for v in stats[k, :4])
    (bx1, bx2), (by1, by2) = _widen(1000.0 * x / w, 1000.0 * (x + bw) / w), _widen(1000.0 * y / h, 1000.0 * (y + bh) / h)
    return (bx1, by1, bx2, by2)


def _widen(a: float, b: float) -> tuple[float, float]:
    """[a, b] widened about its middle to at least `BLOB_MIN_SIDE`, kept inside 0–1000."""
    if b - a >= BLOB_MIN_SIDE:
        return (a, b)
    mid = min(max((a + b) / 2.0, BLOB_MIN_SIDE / 2), 1000.0 - BLOB_MIN_SIDE / 2)
    return (mid - BLOB_MIN_SIDE / 2, mid + BLOB_MIN_SIDE / 2)


class BlobBaseline(OracleModel):
    """`Model` answering the right action with `blob_box` of the current view (frame 1
    for a search)."""

    @property
    def model_id(self) -> str:
        return "baseline:blob"

    def answer(self, request: ModelRequest) -> ModelAnswer:
        gt = _ground_truth(self, request)
        if gt.action == "search_scene_frame":
            out = GroundTruth(gt.action, frame=1, extra={"reasoning": "baseline"})
        else:
            ego = [img for img in request.prompt.images if img.role == "ego"]
            out = GroundTruth(gt.action, box=blob_box(ego[-1].data) if ego else CENTER_BOX,
                              extra={"reasoning": "baseline"})
        return _reply(self, out, request)

    def __repr__(self) -> str:
        return "BlobBaseline()"


ColourRule = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""A colour word's pixels: a boolean mask of the H, S and V planes."""

#: Colour word → its pixels in OpenCV HSV (H 0–179, S and V 0–255), as a person would call them.
COLOUR_WORDS: dict[str, ColourRule] = {
    "red": lambda h, s, v: ((h < 8) | (h >= 170)) & (s >= 90) & (v >= 50),
    "orange": lambda h, s, v: (h >= 8) & (h < 20) & (s >= 110) & (v >= 80),
    "yellow": lambda h, s, v: (h >= 20) & (h < 34) & (s >= 90) & (v >= 80),
    "green": lambda h, s, v: (h >= 34) & (h < 80) & (s >= 70) & (v >= 40),
    "teal": lambda h, s, v: (h >= 80) & (h < 95) & (s >= 70) & (v >= 40),
    "blue": lambda h, s, v: (h >= 95) & (h < 130) & (s >= 80) & (v >= 40),
    "purple": lambda h, s, v: (h >= 130) & (h < 155) & (s >= 60) & (v >= 40),
    "pink": lambda h, s, v: (((h >= 155) & (h < 175)) | (h < 8)) & (s >= 40) & (s < 160) & (v >= 150),
    "white": lambda h, s, v: (s < 30) & (v >= 200),
    "black": lambda h, s, v: v < 50,
    "gray": lambda h, s, v: (s < 30) & (v >= 70) & (v < 190),
    "brown": lambda h, s, v: (h >= 5) & (h < 22) & (s >= 80) & (v >= 40) & (v < 150),
    "beige": lambda h, s, v: (h >= 10) & (h < 30) & (s >= 25) & (s < 90) & (v >= 150),
}
_TASK = re.compile(r"^Move (?P<object>.+?) from the (?P<source>.+?) to the (?P<goal>.+?)\.?$")


def colour_word(text: str) -> str | None:
    """The first colour word (of `COLOUR_WORDS`) in `text`, or None."""
    words: list[str] = re.findall(r"[a-z]+", text.lower())
    for word in words:
        if word in COLOUR_WORDS:
            return word
    return None


def _colour_mask(data: bytes, word: str) -> np.ndarray | None:
    hsv = _decode_hsv(data)
    if hsv is None:
        return None
    h, s, v = (hsv[:, :, i].astype(np.int32) for i in range(3))
    return np.asarray(COLOUR_WORDS[word](h, s, v), dtype=bool)


def colour_word_box(data: bytes, word: str | None) -> tuple[float, float, float, float]:
    """The box (xyxy, 0–1000) of the largest 8-connected region of colour `word` in an
    encoded image, widened to at least `BLOB_MIN_SIDE`; the centre box without a word, an
    image or a pixel of that colour."""
    mask = _colour_mask(data, word) if word else None
    return CENTER_BOX if mask is None else _largest_region_box(mask)


def task_colours(task: str) -> dict[str, str | None]:
    """The colour word the task gives its object, source and goal (None where it gives
    none, or the task is not the paper's sentence), and its first colour word anywhere
    (``"any"``)."""
    first = colour_word(task)
    m = _TASK.match(task.strip())
    if m is None:
        return {"object": first, "source": None, "goal": None, "any": first}
    return {**{k: colour_word(m.group(k)) for k in ("object", "source", "goal")}, "any": first}


class ColourWordBaseline(OracleModel):
    """`Model` answering the right action with the largest region of the task's colour word
    (see the module docstring)."""

    @property
    def model_id(self) -> str:
        return "baseline:colour-word"

    def answer(self, request: ModelRequest) -> ModelAnswer:
        gt = _ground_truth(self, request)
        colours = task_colours(request.prompt.task)
        if gt.action == "search_scene_frame":
            word = colours["object"] or colours["goal"] or colours["any"]
            frames = [img for img in request.prompt.images if img.role == "scene"]
            counts = [int(m.sum()) if word and (m := _colour_mask(img.data, word)) is not None else 0
                      for img in frames]
            frame = 1 + int(np.argmax(counts)) if counts else 1
            out = GroundTruth(gt.action, frame=frame, extra={"reasoning": "baseline"})
        else:
            word = (colours["goal"] if gt.action == "place" else colours["object"]) or colours["any"]
            ego = [img for img in request.prompt.images if img.role == "ego"]
            out = GroundTruth(gt.action, box=colour_word_box(ego[-1].data, word) if ego else CENTER_BOX,
                              extra={"reasoning": "baseline"})
        return _reply(self, out, request)

    def __repr__(self) -> str:
        return "ColourWordBaseline()"


class _Fitted(OracleModel):
    """A baseline fitted on an exported train dataset (`floor_fit.load_fit`)."""
    name = ""

    def __init__(self, dataset: str) -> None:
        super().__init__()
        from owmm_logs.vlm.floor_fit import load_fit
        self.dataset = str(dataset)
        self.fit = load_fit(self.dataset)

    @property
    def model_id(self) -> str:
        return f"baseline:{self.name}?fit={self.dataset}"

    @property
    def decoding(self) -> dict[str, Any]:
        # the train set's digest: a resumed run must be fitted on the same samples
        return {"fit": self.dataset, "fit_samples": self.fit.samples, "fit_digest": self.fit.digest[:16]}

    def _answer(self, action: str, request: ModelRequest) -> ModelAnswer:
        if action == "search_scene_frame":
            out = GroundTruth(action, frame=self.fit.frame, extra={"reasoning": "baseline"})
        else:
            out = GroundTruth(action, box=self.fit.box(action), extra={"reasoning": "baseline"})
        return _reply(self, out, request)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.dataset!r})"


class ConstantBaseline(_Fitted):
    """`Model` answering the right action with the train set's best constant box or frame."""
    name = "constant"

    def answer(self, request: ModelRequest) -> ModelAnswer:
        return self._answer(_ground_truth(self, request).action, request)


class HistoryBaseline(_Fitted):
    """`Model` answering the train set's most frequent action after the prompt's history
    (the constant box or frame with it); it looks at nothing else."""
    name = "history"

    def answer(self, request: ModelRequest) -> ModelAnswer:
        return self._answer(self.fit.action_for(request.prompt.history or ""), request)


class MaskedHistoryBaseline(_Fitted):
    """`Model` answering the train set's most frequent action after the prompt's history
    with the task's names masked (`floor_fit.masked_history`): one sentence, every episode."""
    name = "history-masked"

    def answer(self, request: ModelRequest) -> ModelAnswer:
        return self._answer(self.fit.masked_action_for(request.prompt.history or "", request.prompt.task or ""),
                            request)


class RandomBaseline:
    """`Model` answering a random valid action, frame and box, seeded per step."""

    def __init__(self, seed: int = 0) -> None:
        from owmm_logs.agent.parse import format_answer
        self._format = format_answer
        self.seed = int(seed)

    @property
    def model_id(self) -> str:
        return f"baseline:random?seed={self.seed}"

    @property
    def decoding(self) -> dict[str, Any]:
        return {"seed": self.seed}

    def _rng(self, step_id: str) -> np.random.Generator:
        return _step_rng(self.seed, step_id)

    def answer(self, request: ModelRequest) -> ModelAnswer:
        rng = self._rng(request.step_id)
        action = ACTIONS[int(rng.integers(len(ACTIONS)))]
        if action == "search_scene_frame":
            text = self._format(action, frame=int(rng.integers(1, _scene_frames(request) + 1)), reasoning="baseline",
                                summarization="")
        else:
            x1, y1 = (float(v) for v in rng.uniform(0.0, 1000.0 - RANDOM_MIN_SIDE, 2))
            x2 = float(rng.uniform(x1 + RANDOM_MIN_SIDE, 1000.0))
            y2 = float(rng.uniform(y1 + RANDOM_MIN_SIDE, 1000.0))
            text = self._format(action, box=(x1, y1, x2, y2), reasoning="baseline", summarization="")
        return ModelAnswer(text=text, model_id=self.model_id, latency_s=None)

    def close(self) -> None:
        pass

    def __repr__(self) -> str:
        return f"RandomBaseline(seed={self.seed})"

"""The authors' second image variant, ``arm_workspace_rgb``, made from any simulator log.

Every step of an `owmm record` log carries the arm's reachable points in its view (the step
record's ``green_points``, (col, row) pixels) and the visible boxes of the object and the
goal receptacle (the ground truth's ``extra.object_box`` / ``goal_box``). An export with
``arm_workspace`` turns each sample into the authors' arm-workspace sample:

* the current view with the points drawn green (a log recorded with ``--arm-workspace``
  already holds the drawn view the model saw), and their prompt paragraph about them;
* their three label checks (`annotation.py`): a pick sample needs ≥ 1 green point on the
  object's box and a place sample ≥ 13 on the goal's — an episode failing either is left
  out whole, as theirs; a navigation frame with ≥ 1 point on the object (before the pick)
  or > 5 on the goal (after it) is relabelled as that pick / place, its box the target's;
* their arm-variant answer texts (``extra.reasoning_arm``, written by the expert).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from owmm_logs.agent.green_points import (
    NAV_PICK_MIN_POINTS,
    NAV_PLACE_MORE_THAN,
    PICK_MIN_POINTS,
    PLACE_MIN_POINTS,
    count_points_in_norm_box,
    draw_green_points,
)
from owmm_logs.agent.prompt import build_prompt
from owmm_logs.agent.records import image_ref
from owmm_logs.agent.types import GroundTruth
from owmm_logs.digest import request_key
from owmm_logs.images import decode_image, encode_png

CHECK_REASON = "green_point_check"
"""The export's reason for an episode left out by the pick / place checks."""


def step_points(record: Mapping[str, Any]) -> np.ndarray | None:
    """A step record's green points as (N, 2) int, None when it has none recorded."""
    pts = record.get("green_points")
    if not isinstance(pts, list):
        return None
    try:
        arr = np.asarray(pts, dtype=np.int64).reshape(-1, 2)
    except (TypeError, ValueError):
        return None
    return arr


def _box(gt: GroundTruth, key: str) -> tuple[float, float, float, float] | None:
    b = gt.extra.get(key)
    if isinstance(b, (list, tuple)) and len(b) == 4 and all(isinstance(v, (int, float)) for v in b):
        x1, y1, x2, y2 = (float(v) for v in b)
        return (x1, y1, x2, y2)
    return None


def _count(points: np.ndarray, box: Sequence[float] | None, size: tuple[int, int]) -> int:
    return 0 if box is None else count_points_in_norm_box(points, box, size)


def passes_checks(gt: GroundTruth, points: np.ndarray | None, size: tuple[int, int]) -> bool:
    """The authors' check of a pick / place sample (other samples pass)."""
    if gt.action not in ("pick", "place"):
        return True
    if points is None:
        return False
    if gt.action == "pick":
        return _count(points, gt.box, size) >= PICK_MIN_POINTS
    return _count(points, gt.box, size) >= PLACE_MIN_POINTS


def relabelled(gt: GroundTruth, points: np.ndarray, size: tuple[int, int], picked: bool) -> GroundTruth:
    """A navigation label whose target already has the green points as the authors' pick /
    place label (its box the target's), else the label with the arm variant's texts."""
    extra = dict(gt.extra)
    if isinstance(extra.get("reasoning_arm"), str):
        extra["reasoning"] = extra["reasoning_arm"]
    if gt.action != "nav_to_point":
        return replace(gt, extra=extra)
    target = _box(gt, "goal_box" if picked else "object_box")
    n = _count(points, target, size)
    if target is None or not (n > NAV_PLACE_MORE_THAN if picked else n >= NAV_PICK_MIN_POINTS):
        return replace(gt, extra=extra)
    for key in ("reasoning", "summarization"):
        if isinstance(extra.get(f"{key}_arm_arrival"), str):
            extra[key] = extra[f"{key}_arm_arrival"]
    extra["relabelled_from"] = "nav_to_point"
    return GroundTruth("place" if picked else "pick", box=target, frame=None, point=None, extra=extra)


def arm_question(sample: Any, points: np.ndarray, drawn: bool) -> tuple[Any, dict[str, Any]]:
    """The sample's question as the arm variant asks it: the current view with its green
    points (drawn here unless the log's view already holds them) and the paragraph; and the
    request record to match (the logged fingerprint kept as ``logged_input_fingerprint``)."""
    prompt = sample.prompt
    ego = prompt.images[-1]
    if not drawn:
        rgb = decode_image(ego.data)
        ego = replace(ego, data=encode_png(draw_green_points(rgb, points)), format="png")
    arm = build_prompt(prompt.task, prompt.images[:-1], ego, prompt.history, arm_workspace=True)
    logged = sample.request
    out = {k: v for k, v in logged.items() if k != "parts"}
    fp = arm.fingerprint
    out.update({"images": [image_ref(img) for img in arm.images], "prompt_version": arm.version,
                "input_fingerprint": fp,
                "logged_input_fingerprint": logged.get("logged_input_fingerprint", logged.get("input_fingerprint"))})
    if "request_key" in out:
        model, decoding = logged.get("model"), logged.get("decoding")
        out["request_key"] = (request_key(fp, model, decoding)
                              if isinstance(model, str) and isinstance(decoding, dict) else None)
    return arm, out

"""Ground-truth labels for real-world evaluation, from a JSON or TOML sidecar.

A real recording knows no task and no expert action; a labels file adds both, so that
`owmm replay` can score a model on real frames (decision, retrieval, grounding) as the
paper's real-world table does. TOML::

    task = "Move the red mug from the oak dining table to the white sofa."
    scene = "lab_kitchen"              # optional
    episode_id = "fetch_lab_0001"      # optional

    [[steps]]                          # one per step, in step order (or with `index`)
    action = "search_scene_frame"
    frame = 3                          # 1-based scene frame index
    time = 4.0                         # optional: the step's time (see --steps times:FILE)

    [[steps]]
    action = "pick"
    box = [412, 300, 520, 410]         # xyxy in 0–1000 of the step's view ([[…]] accepted)

JSON: the same keys (`{"task": …, "steps": [{…}, …]}`), or just the list of steps.
Other keys of a step go into the ground truth's `extra`.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from owmm_logs import contract
from owmm_logs.agent.types import GroundTruth
from recorders.rosbag.errors import LabelsError, read_user_text

_STEP_KEYS = ("index", "time", "action", "box", "frame", "point")
_TOP_KEYS = ("task", "scene", "episode_id", "steps")


@dataclass(frozen=True)
class Labels:
    path: Path
    steps: dict[int, GroundTruth] = field(default_factory=dict)
    task: str | None = None
    scene: str | None = None
    episode_id: str | None = None

    def check_fits(self, n_steps: int, n_scene_frames: int) -> None:
        """Raise LabelsError if a label names a step or scene frame the log does not have."""
        for i, gt in sorted(self.steps.items()):
            if i >= n_steps:
                raise LabelsError(f"{self.path}: labels step {i}, but the conversion made "
                                  f"{n_steps} step(s)")
            if gt.frame is not None and gt.frame > n_scene_frames:
                raise LabelsError(f"{self.path}: step {i} labels scene frame {gt.frame}, but the log "
                                  f"has {n_scene_frames} scene frame(s)")


def _numbers(v: Any, n: int) -> list[float] | None:
    if isinstance(v, list) and len(v) == 1 and isinstance(v[0], list):
        v = v[0]
    if (not isinstance(v, list) or len(v) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
        return None
    return [float(x) for x in v]


def _step(path: Path, i: int, d: Any) -> GroundTruth:
    where = f"{path}: steps[{i}]"
    if not isinstance(d, dict):
        raise LabelsError(f"{where} must be a table/object")
    action = d.get("action")
    if action not in contract.ACTIONS:
        raise LabelsError(f"{where}: action {action!r} is not one of {', '.join(contract.ACTIONS)}")
    box = frame = point = None
    if action == "search_scene_frame":
        frame = d.get("frame")
        if not isinstance(frame, int) or isinstance(frame, bool) or frame < 1:
            raise LabelsError(f"{where}: search_scene_frame needs a 1-based 'frame' index")
    else:
        b = _numbers(d.get("box"), 4)
        if b is None:
            raise LabelsError(f"{where}: {action} needs a 'box' [x1, y1, x2, y2] in 0–1000")
        if not (0 <= b[0] < b[2] <= 1000 and 0 <= b[1] < b[3] <= 1000):
            raise LabelsError(f"{where}: box {b} is not x1 < x2, y1 < y2 within 0–1000")
        box = (b[0], b[1], b[2], b[3])
    if d.get("point") is not None:
        p = _numbers(d["point"], 3)
        if p is None:
            raise LabelsError(f"{where}: 'point' must be [x, y, z] in map (metres)")
        point = (p[0], p[1], p[2])
    extra = {k: v for k, v in d.items() if k not in _STEP_KEYS}
    return GroundTruth(action=action, box=box, frame=frame, point=point, extra=extra)


def _parse_doc(path: Path, text: str) -> Any:
    suffix = path.suffix.lower()
    if suffix == ".toml":
        try:
            return tomllib.loads(text)
        except (tomllib.TOMLDecodeError, RecursionError) as e:     # nested too deeply: RecursionError
            raise LabelsError(f"{path}: not valid TOML ({e})") from None
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as e:
        if suffix == ".json":
            raise LabelsError(f"{path}: not valid JSON ({e})") from None
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError):
        raise LabelsError(f"{path}: neither JSON nor TOML") from None


def load_labels(path: str | Path) -> Labels:
    """Read and validate a labels file; LabelsError (naming the file) when it is wrong."""
    p = Path(path)
    text = read_user_text(p, "labels file", LabelsError)
    doc = _parse_doc(p, text)
    if isinstance(doc, list):
        doc = {"steps": doc}
    if not isinstance(doc, dict):
        raise LabelsError(f"{p}: expected a table/object with 'steps', or a list of steps")
    unknown = set(doc) - set(_TOP_KEYS)
    if unknown:
        raise LabelsError(f"{p}: unknown key(s) {', '.join(sorted(unknown))} (expected {', '.join(_TOP_KEYS)})")
    for key in ("task", "scene", "episode_id"):
        if key in doc and not isinstance(doc[key], str):
            raise LabelsError(f"{p}: '{key}' must be a string")
    items = doc.get("steps", [])
    if not isinstance(items, list):
        raise LabelsError(f"{p}: 'steps' must be a list")
    steps: dict[int, GroundTruth] = {}
    for i, d in enumerate(items):
        gt = _step(p, i, d)
        idx = d.get("index", i)
        if not isinstance(idx, int) or isinstance(idx, bool) or idx < 0:
            raise LabelsError(f"{p}: steps[{i}]: 'index' must be a step index ≥ 0")
        if idx in steps:
            raise LabelsError(f"{p}: step {idx} is labelled twice")
        steps[idx] = gt
    return Labels(p, steps, doc.get("task"), doc.get("scene"), doc.get("episode_id"))

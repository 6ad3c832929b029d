"""Data types of the agent contract shared by the prompt builder, the models and the log."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from owmm_logs.digest import sha256_hex


@dataclass(frozen=True)
class PromptImage:
    """One image of a prompt: its encoded bytes (exactly what the model sees) and where
    in the log they live."""
    data: bytes
    format: str                 # "png" | "jpeg"
    role: str                   # "scene" | "ego"
    index: int                  # 1-based Image-N number in the prompt
    topic: str = ""             # log topic holding these bytes
    stamp_ns: int = 0           # log time of that message

    @cached_property
    def sha256(self) -> str:
        """Computed once: a step's prompt is digested several times (fingerprint, request
        record, drift check) and the scene frames are the same every step."""
        return sha256_hex(self.data)


@dataclass(frozen=True)
class Prompt:
    """A built prompt: one user message of interleaved text and images.

    `parts` is the message content in order: ``{"type": "text", "text": str}`` or
    ``{"type": "image", "image": i}`` where ``i`` indexes `images` (0-based).
    """
    version: str
    task: str
    history: str
    parts: tuple[dict[str, Any], ...]
    images: tuple[PromptImage, ...]
    fingerprint: str            # digest.input_fingerprint(version, text parts, image digests)

    @property
    def text_parts(self) -> list[str]:
        return [p["text"] for p in self.parts if p["type"] == "text"]

    @property
    def text(self) -> str:
        """The prompt as one string, images shown as `<image>` placeholders."""
        return "".join(p["text"] if p["type"] == "text" else "<image>" for p in self.parts)


@dataclass(frozen=True)
class GroundTruth:
    """What the expert did at a step (from the simulator or a labels file)."""
    action: str                                  # one of contract.ACTIONS
    box: tuple[float, float, float, float] | None = None   # xyxy, 0–1000
    frame: int | None = None                     # 1-based scene frame index
    point: tuple[float, float, float] | None = None        # 3D target in map, when known
    extra: dict[str, Any] = field(default_factory=dict)    # e.g. reasoning / summarization hints

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"action": self.action,
                               "box": list(self.box) if self.box is not None else None,
                               "frame": self.frame,
                               "point": list(self.point) if self.point is not None else None}
        if self.extra:
            out["extra"] = dict(self.extra)
        return out

    @classmethod
    def from_json(cls, d: dict[str, Any] | None) -> GroundTruth | None:
        """Raises ValueError for a malformed record (a box that is not 4 numbers, a point
        that is not 3, a frame that is not an int): ground truth is never guessed."""
        if not d:
            return None
        if not isinstance(d, dict) or not isinstance(d.get("action"), str):
            raise ValueError("ground truth needs an 'action' string")
        frame = d.get("frame")
        if frame is not None and (isinstance(frame, bool) or not isinstance(frame, int)):
            raise ValueError(f"ground-truth frame {frame!r} is not an integer")
        return cls(action=d["action"], box=_box(d.get("box")), frame=frame, point=_point(d.get("point")),
                   extra=dict(d.get("extra") or {}))


def _box(v: Any) -> tuple[float, float, float, float] | None:
    nums = _numbers(v, 4, "box")
    if nums is None:
        return None
    x1, y1, x2, y2 = nums
    return (x1, y1, x2, y2)


def _point(v: Any) -> tuple[float, float, float] | None:
    nums = _numbers(v, 3, "point")
    if nums is None:
        return None
    x, y, z = nums
    return (x, y, z)


def _numbers(v: Any, n: int, what: str) -> tuple[float, ...] | None:
    if v is None:
        return None
    if (not isinstance(v, (list, tuple)) or len(v) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        raise ValueError(f"ground-truth {what} {v!r} is not {n} numbers")
    return tuple(float(x) for x in v)

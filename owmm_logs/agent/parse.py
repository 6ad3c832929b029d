"""Turn a model's raw answer into an `Action` — never raising, in bounded time.

Real models wrap their JSON in code fences or prose, answer with Python-dict quoting,
write the box as a list, a nested list or a string, or answer nonsense. Every answer
becomes either a valid action or an invalid one with a human-readable `error`; both are
logged (docs/design.md §4), so the parser must not crash a recording or a replay.

Bounded time: answers longer than `MAX_ANSWER_CHARS` are rejected outright; below that
the object finder is one linear scan, at most `MAX_CANDIDATES` candidate objects are
decoded, and the Python-literal fallback sees at most `MAX_LITERAL_CHARS` in all. The
only regular expressions run on short, bounded strings and have no nested quantifiers.
"""

from __future__ import annotations

import ast
import json
import math
import re
import warnings
from dataclasses import dataclass
from typing import Any

from owmm_logs.contract import ACTIONS

MAX_ANSWER_CHARS = 100_000
MAX_CANDIDATES = 64
MAX_LITERAL_CHARS = 16_384
_MAX_DEPTH = 32
_MAX_INFO_CHARS = 2_000

_SEARCH = "search_scene_frame"
BOX_ACTIONS = tuple(a for a in ACTIONS if a != _SEARCH)
"""The actions answered with a box (every action but ``search_scene_frame``)."""
_ACTION_KEYS = ("action", "action_name")
_INFO_KEYS = ("action_information", "action_info", "answer_info", "information")
_BOX_TAGS = ("<box>", "</box>", "<|box_start|>", "<|box_end|>", "<ref>", "</ref>")
_SCAN = re.compile(r"[{}\"'\\]")
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_BOX_CHARS = frozenset("0123456789.,+-eE []()\t\r\n;")
_FRAME_STR = re.compile(r"(?:image|frame)?[-_ #:]?(\d{1,6})", re.IGNORECASE)

BOX_FORMATS = ("xyxy", "xywh")
"""How an answer (or a training label) writes a box: ``xyxy`` is ``[[x1, y1, x2, y2]]`` (the
prompt's format and our ground truth's), ``xywh`` is ``[[x, y, w, h]]`` (the authors'
training labels). Both in 0–1000 units; a parsed `Action.box` is always xyxy."""


@dataclass(frozen=True)
class Action:
    """A parsed answer.

    `valid` is True only for a complete, in-range action. An invalid action keeps what
    could be read (`kind` when the action name was recognised, `reasoning`,
    `summarization`) so logs show what the model meant — consumers must test `valid`
    before trusting `kind`, `box` or `frame`.
    """
    valid: bool
    kind: str | None = None
    box: tuple[float, float, float, float] | None = None   # x1, y1, x2, y2 in 0–1000
    frame: int | None = None                               # 1-based scene frame index
    reasoning: str | None = None
    summarization: str | None = None
    error: str | None = None

    @property
    def center(self) -> tuple[float, float] | None:
        """Centre of the box (0–1000 units), the point the planners go for."""
        if self.box is None:
            return None
        x1, y1, x2, y2 = self.box
        return ((x1 + x2) / 2.0, (y1 + y2) / 2.0)

    def to_json(self) -> dict[str, Any]:
        return {"valid": self.valid, "kind": self.kind,
                "box": list(self.box) if self.box is not None else None,
                "frame": self.frame, "reasoning": self.reasoning,
                "summarization": self.summarization, "error": self.error}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Action:
        box = d.get("box")
        return cls(valid=bool(d.get("valid")), kind=d.get("kind"),
                   box=tuple(float(v) for v in box) if box is not None else None,  # type: ignore[arg-type]  # as logged by to_json: 4 numbers, not re-checked
                   frame=d.get("frame"), reasoning=d.get("reasoning"),
                   summarization=d.get("summarization"), error=d.get("error"))


class _Bad(Exception):
    """An answer problem; its message becomes `Action.error`."""


# --- finding the object -------------------------------------------------------
def _object_spans(text: str) -> tuple[list[tuple[int, int]], bool]:
    """Top-level ``{…}`` spans, found in one linear scan that skips quoted strings.

    Quotes only count inside braces, so apostrophes in prose ("robot's") cannot open a
    string. Returns the spans (at most `MAX_CANDIDATES`, the last ones kept) and whether
    an object was still open at the end of the text (a truncated answer).
    """
    spans: list[tuple[int, int]] = []
    depth = 0
    start = -1
    quote = ""
    escape_at = -2          # position of the backslash whose next character is escaped
    for m in _SCAN.finditer(text):
        c = m.group()
        i = m.start()
        if quote:
            if i == escape_at + 1:
                escape_at = -2
            elif c == "\\":
                escape_at = i
            elif c == quote:
                quote = ""
            continue
        if c == "{":
            if depth == 0:
                start = i
            depth += 1
        elif c == "}":
            if depth > 0:
                depth -= 1
                if depth == 0:
                    spans.append((start, i + 1))
                    if len(spans) > MAX_CANDIDATES:
                        del spans[0]
        elif depth > 0 and c in "\"'":
            quote = c
    return spans, depth > 0


_NAMES = {"true": True, "false": False, "null": None, "none": None,
          "True": True, "False": False, "None": None}


def _literal(node: ast.AST, depth: int = 0) -> Any:
    """A safe evaluator for JSON-like Python literals (accepts true/false/null too)."""
    if depth > _MAX_DEPTH:
        raise ValueError("too deeply nested")
    if isinstance(node, ast.Constant) and isinstance(node.value, (str, int, float, bool, type(None))):
        return node.value
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _literal(node.operand, depth + 1)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return -v if isinstance(node.op, ast.USub) else v
        raise ValueError("sign on a non-number")
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(e, depth + 1) for e in node.elts]
    if isinstance(node, ast.Dict):
        out = {}
        for k, v in zip(node.keys, node.values):
            if k is None:
                raise ValueError("dict unpacking")
            out[_literal(k, depth + 1)] = _literal(v, depth + 1)
        return out
    raise ValueError(f"not a literal: {type(node).__name__}")


def _decode(src: str, budget: list[int]) -> tuple[Any, str | None]:
    """Decode one candidate as JSON, else as a Python literal; (value, error)."""
    try:
        return json.loads(src, strict=False), None   # raw newlines in strings are common
    except Exception as e:  # noqa: BLE001 - any decoder failure is an answer problem
        json_error = f"{type(e).__name__}: {e}"
    if len(src) > budget[0]:
        return None, json_error
    budget[0] -= len(src)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tree = ast.parse(src, mode="eval")
        return _literal(tree.body), None
    except Exception:  # noqa: BLE001 - SyntaxError, RecursionError, MemoryError, ValueError…
        return None, json_error


def _norm_key(k: Any) -> str:
    return str(k).strip().lower().replace(" ", "_").replace("-", "_")


def _find_answer(text: str) -> dict[str, Any]:
    """The answer object: the last decodable top-level object that names an action."""
    stripped = text.strip()
    if stripped.startswith('"') and stripped.endswith('"'):
        # a JSON string holding the JSON answer (double-encoded)
        try:
            inner = json.loads(stripped)
        except Exception:  # noqa: BLE001 - not JSON after all (or too deep): read the text as it is
            inner = None
        if isinstance(inner, str) and len(inner) < len(stripped):
            return _find_answer(inner)
    spans, still_open = _object_spans(text)
    budget = [MAX_LITERAL_CHARS]
    first_error: str | None = None
    found_dict = False
    best: dict[str, Any] | None = None
    for a, b in spans:
        value, err = _decode(text[a:b], budget)
        if err is not None:
            first_error = first_error or err
            continue
        if not isinstance(value, dict):
            continue
        found_dict = True
        norm = {_norm_key(k): v for k, v in value.items()}
        if any(k in norm for k in _ACTION_KEYS):
            best = norm
    if best is not None:
        return best
    if found_dict:
        raise _Bad("the JSON object has no 'action' key")
    if still_open:
        raise _Bad("truncated JSON: the answer ends before its object is closed")
    if first_error is not None:
        raise _Bad(f"the answer's object is neither JSON nor a Python dict ({first_error[:200]})")
    raise _Bad("no JSON object in the answer")


# --- reading the fields -------------------------------------------------------
def _number(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Bad(f"box value {v!r:.40} is not a number")
    f = float(v)
    if not math.isfinite(f):
        raise _Bad(f"box value {v!r} is not a finite number")
    return f


def _box_from_list(v: list[Any]) -> list[Any]:
    """The 4 values of a flat ``[x1, y1, x2, y2]``, nested ``[[…]]`` or corner-pair
    ``[[x1, y1], [x2, y2]]`` list."""
    if v and all(isinstance(e, list) for e in v):
        if len(v) == 2 and all(len(e) == 2 and not any(isinstance(x, list) for x in e) for e in v):
            return [*v[0], *v[1]]
        if len(v) != 1:
            raise _Bad(f"{len(v)} boxes given, expected exactly one")
        v = v[0]
    if any(isinstance(e, list) for e in v):
        raise _Bad("box is nested too deeply")
    return v


def _box_from_string(s: str) -> list[Any]:
    s = s.strip()
    if len(s) > _MAX_INFO_CHARS:
        raise _Bad("action_information is too long to be a box")
    for tag in _BOX_TAGS:
        s = s.replace(tag, " ")
    s = s.strip()
    if not s:
        raise _Bad("box is empty")
    if s[0] in "[(":
        try:
            value = json.loads(s)
        except Exception:  # noqa: BLE001 - not a JSON list (or too deep): read it as text below
            value = None
        if isinstance(value, list):
            return _box_from_list(value)
    if not set(s) <= _BOX_CHARS:
        raise _Bad(f"box {s[:60]!r} is not numeric")
    return [float(x) for x in _NUMBER.findall(s)]


def _read_box(info: Any, box_format: str) -> tuple[float, float, float, float]:
    if info is None:
        raise _Bad("box missing: action_information is empty")
    if isinstance(info, str):
        values = _box_from_string(info)
    elif isinstance(info, list):
        values = _box_from_list(info)
    elif isinstance(info, dict):
        raise _Bad("box given as an object, expected [[x1, y1, x2, y2]]")
    else:
        raise _Bad(f"box {info!r:.40} is not a list of 4 numbers")
    if len(values) != 4:
        raise _Bad(f"box needs 4 numbers [x1, y1, x2, y2], got {len(values)}")
    a, b, c, d = (_number(v) for v in values)
    if box_format == "xywh":
        if c < 0 or d < 0:
            raise _Bad(f"box [{a:g}, {b:g}, {c:g}, {d:g}] has a negative width or height")
        c, d = a + c, b + d
    for v in (a, b, c, d):
        if not 0.0 <= v <= 1000.0:
            raise _Bad(f"box [{a:g}, {b:g}, {c:g}, {d:g}] lies outside 0–1000")
    if c < a or d < b:
        raise _Bad(f"box [{a:g}, {b:g}, {c:g}, {d:g}] has x2 < x1 or y2 < y1: not an "
                   f"[x1, y1, x2, y2] box (an [x, y, w, h] answer needs box_format='xywh')")
    return (a, b, c, d)


def _read_frame(info: Any, num_frames: int) -> int:
    if info is None:
        raise _Bad("frame index missing: action_information is empty")
    if isinstance(info, list) and len(info) == 1:
        info = info[0]
    if isinstance(info, bool):
        raise _Bad(f"frame index {info!r} is not a number")
    if isinstance(info, float) and info.is_integer():
        info = int(info)
    if isinstance(info, str):
        s = info.strip().strip("\"'[]() ")
        m = _FRAME_STR.fullmatch(s) if len(s) <= 20 else None
        if m is None:
            raise _Bad(f"frame index {info[:40]!r} is not an integer")
        info = int(m.group(1))
    if not isinstance(info, int):
        raise _Bad(f"frame index {info!r:.40} is not an integer")
    if not 1 <= info <= num_frames:
        raise _Bad(f"frame index {info} is outside 1…{num_frames}")
    return info


def _opt_text(v: Any) -> str | None:
    if v is None or isinstance(v, str):
        return v
    try:
        return json.dumps(v, ensure_ascii=False)
    except Exception:  # noqa: BLE001 - a value json cannot write (an object, a cycle, too deep…) is shown as str
        return str(v)


def _norm_action(v: Any) -> str | None:
    if not isinstance(v, str):
        return None
    k = v.strip().strip("\"'`").strip().lower().replace("-", "_").replace(" ", "_")
    return k if k in ACTIONS else None


def _parse(text: Any, num_frames: int, box_format: str) -> Action:
    if isinstance(text, (bytes, bytearray)):
        text = bytes(text).decode("utf-8", errors="replace")
    if not isinstance(text, str):
        return Action(valid=False, error=f"the answer is not text ({type(text).__name__})")
    if not text.strip():
        return Action(valid=False, error="empty answer")
    if len(text) > MAX_ANSWER_CHARS:
        return Action(valid=False, error=f"answer too long ({len(text)} characters, "
                                         f"limit {MAX_ANSWER_CHARS})")
    try:
        obj = _find_answer(text)
    except _Bad as e:
        return Action(valid=False, error=str(e))
    reasoning = _opt_text(obj.get("reasoning"))
    summarization = _opt_text(obj.get("summarization"))
    raw = next((obj[k] for k in _ACTION_KEYS if k in obj), None)
    kind = _norm_action(raw)
    if kind is None:
        if raw is None or (isinstance(raw, str) and not raw.strip()):
            err = "the 'action' is empty"
        else:
            err = f"unknown action {raw!r:.60}; expected one of {', '.join(ACTIONS)}"
        return Action(valid=False, reasoning=reasoning, summarization=summarization, error=err)
    info = next((obj[k] for k in _INFO_KEYS if k in obj), None)
    try:
        if kind == _SEARCH:
            return Action(valid=True, kind=kind, frame=_read_frame(info, num_frames),
                          reasoning=reasoning, summarization=summarization)
        return Action(valid=True, kind=kind, box=_read_box(info, box_format),
                      reasoning=reasoning, summarization=summarization)
    except _Bad as e:
        return Action(valid=False, kind=kind, reasoning=reasoning, summarization=summarization,
                      error=f"{kind}: {e}")


def parse_action(text: str, num_frames: int = 8, *, box_format: str = "xyxy") -> Action:
    """Parse a model answer; never raises.

    Accepted: bare JSON; JSON in ````` / ```json fences or among prose (the last object
    that has an ``action`` key wins, so drafts before a final answer are skipped);
    Python-dict quoting (single quotes, True/False/None, trailing commas — decoded by a
    safe literal evaluator, never `eval`); a JSON string holding the JSON answer.

    ``action_information`` for ``nav_to_point`` / ``pick`` / ``place`` is one box in
    0–1000 coordinates of the current view: a flat list ``[x1, y1, x2, y2]``, a nested
    ``[[x1, y1, x2, y2]]``, or a string of either, optionally wrapped in ``<box>…</box>``
    (``"<box>1,2,3,4</box>"`` too). For ``search_scene_frame`` it is a 1-based frame
    index: an int, an integral float, a digit string ("3") or "Image-3".

    Box convention (`BOX_FORMATS`): by default **xyxy**, as the prompt shows the model
    (``<box>[[x1, y1, x2, y2]]</box>``) and the authors' evaluation code reads it. A box
    with x2 < x1 or y2 < y1 is *rejected* (invalid, with a reason), not guessed to be the
    ``[x, y, w, h]`` form the authors' training labels use — a guess would silently misread
    every xywh box whose width happens to exceed its x. Answers of a model trained on such
    labels are parsed with ``box_format="xywh"``; the returned `Action.box` is xyxy either way.

    Invalid (``valid=False`` and a reason in ``error``): empty or over-long text, no
    object, truncated JSON, a missing or unknown action, a missing / short / long /
    non-numeric / non-finite / out-of-range / inverted box, several boxes, a frame
    index outside 1…`num_frames`.
    """
    try:
        if box_format not in BOX_FORMATS:
            return Action(valid=False, error=f"unknown box_format {box_format!r}")
        return _parse(text, int(num_frames), box_format)
    except Exception as e:  # noqa: BLE001 - the contract is: never raise
        return Action(valid=False, error=f"unparseable answer ({type(e).__name__})")


def format_answer(kind: str, box: tuple[float, float, float, float] | None = None,
                  frame: int | None = None, reasoning: str = "", summarization: str = "", *,
                  box_format: str = "xyxy") -> str:
    """The canonical answer text, in the paper's format.

    Keys in the prompt's order (reasoning, action, action_information, summarization).
    `box` is always given as (x1, y1, x2, y2) in 0–1000. It is written as a string —
    ``"[[x1, y1, x2, y2]]"`` (`box_format` ``xyxy``) or ``"[[x, y, w, h]]"`` (``xywh``, the
    authors' training labels) — of integer coordinates: the corners are rounded first
    and the width and height are their differences, so `parse_action` with the same
    `box_format` gives the same box either way. The authors' labels hold it as a string
    and their agent decodes it with `json.loads`; a frame is an int. Raises `ValueError`
    for an unknown action or box format, or missing / out-of-range arguments: this builds
    training data and oracle answers, where a bad action is a bug, not a model answer.
    """
    if box_format not in BOX_FORMATS:
        raise ValueError(f"unknown box_format {box_format!r}; expected one of {', '.join(BOX_FORMATS)}")
    if kind not in ACTIONS:
        raise ValueError(f"unknown action {kind!r}; expected one of {', '.join(ACTIONS)}")
    info: Any
    if kind == _SEARCH:
        if isinstance(frame, bool) or not isinstance(frame, int) or frame < 1:
            raise ValueError(f"search_scene_frame needs a 1-based frame index, got {frame!r}")
        info = frame
    else:
        if box is None or len(box) != 4:
            raise ValueError(f"{kind} needs a box (x1, y1, x2, y2), got {box!r}")
        ints = []
        for v in box:
            f = float(v)
            if not math.isfinite(f) or not -0.5 < f < 1000.5:
                raise ValueError(f"box value {v!r} lies outside 0–1000")
            ints.append(min(1000, max(0, int(math.floor(f + 0.5)))))
        if ints[2] < ints[0] or ints[3] < ints[1]:
            raise ValueError(f"box {box!r} has x2 < x1 or y2 < y1")
        if box_format == "xywh":
            ints = [ints[0], ints[1], ints[2] - ints[0], ints[3] - ints[1]]
        info = json.dumps([ints])
    return json.dumps({"reasoning": reasoning, "action": kind, "action_information": info,
                       "summarization": summarization}, ensure_ascii=False)

"""When steps and scene frames are taken: the `--steps` and `--scene-frames` specs.

    --steps         auto | agent | every:SECONDS | times:FILE
    --scene-frames  auto | spread:N | every:SECONDS | times:FILE

* `auto` steps: the on-robot agent topics when the bag has them, else `every:2`.
* `every:S` keyframes start at the first camera frame, one every S seconds.
* `spread:N` takes N frames at the centres of N equal slices of the camera's time range
  (the tour); `auto` scene frames are the robot's recorded scene frames when the bag has
  them, else `spread:8` (the prompt's Image-1 … Image-8).
* `times:FILE` lists times in seconds from the start of the recording (as `ros2 bag info`
  and `rosbag info` count), or absolute bag times with an `ns` suffix. FILE is text (one
  time per line, `#` comments), or TOML / JSON with a `times` list or `[[steps]]` tables
  with a `time` key — so a labels file can also say when its steps are.

Each target time takes the camera frame nearest to it; a frame chosen twice counts once.
"""

from __future__ import annotations

import bisect
import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from recorders.rosbag.errors import ScheduleError, read_user_text

NS = 1_000_000_000
DEFAULT_EVERY_S = 2.0
DEFAULT_SCENE_FRAMES = 8
OUTSIDE_SLACK_NS = NS // 2   # a listed time this far outside the camera's range is skipped
MAX_SECONDS = float(2**63 // NS)   # ~292 years: any time or interval beyond has no nanosecond stamp
MAX_STEPS = 100_000
"""The most targets a schedule may produce (a log of that many steps is ~tens of GB)."""


@dataclass(frozen=True)
class TimePoint:
    value_ns: int
    absolute: bool              # True: a bag time; False: ns from the recording's start

    def resolve(self, bag_start_ns: int) -> int:
        return self.value_ns if self.absolute else bag_start_ns + self.value_ns


@dataclass(frozen=True)
class Schedule:
    """A parsed spec. `text` is the spec as given (it goes into the log's metadata)."""
    kind: str                    # "auto" | "agent" | "every" | "spread" | "times"
    text: str
    seconds: float = 0.0
    count: int = 0
    times: tuple[TimePoint, ...] = ()

    def targets(self, first_ns: int, last_ns: int, bag_start_ns: int) -> list[int]:
        """Target times (ns) over a camera stream spanning [first_ns, last_ns]."""
        if self.kind == "every":
            step = max(1, int(round(self.seconds * NS)))
            n = (last_ns - first_ns) // step + 1
            if n > MAX_STEPS:
                raise ScheduleError(f"{self.text!r} gives {n} targets over {(last_ns - first_ns) / NS:.3f} s of "
                                    f"camera frames; at most {MAX_STEPS} (choose a longer interval)")
            return [first_ns + k * step for k in range(int(n))]
        if self.kind == "spread":
            span = last_ns - first_ns
            return [first_ns + int((2 * k + 1) * span // (2 * self.count)) for k in range(self.count)]
        if self.kind == "times":
            return [t.resolve(bag_start_ns) for t in self.times]
        raise ValueError(f"schedule {self.text!r} has no target times")


def _seconds(spec: str, option: str, value: str) -> float:
    try:
        s = float(value)
    except ValueError:
        raise ScheduleError(f"{option} {spec!r}: {value!r} is not a number of seconds") from None
    if not math.isfinite(s) or s <= 0 or s > MAX_SECONDS:
        raise ScheduleError(f"{option} {spec!r}: the interval must be a positive number of seconds "
                            f"(at most {MAX_SECONDS:.0f})")
    return s


def parse_steps(spec: str) -> Schedule:
    """Parse `--steps`."""
    return _parse(spec, "--steps", ("auto", "agent", "every", "times"))


def parse_scene_frames(spec: str) -> Schedule:
    """Parse `--scene-frames`."""
    return _parse(spec, "--scene-frames", ("auto", "spread", "every", "times"))


def _parse(spec: str, option: str, kinds: Sequence[str]) -> Schedule:
    text = spec.strip()
    head, sep, arg = text.partition(":")
    arg_of = {"every": "SECONDS", "spread": "N", "times": "FILE"}
    usage = " | ".join(f"{k}:{arg_of[k]}" if k in arg_of else k for k in kinds)
    if head not in kinds or (head in ("auto", "agent")) == bool(sep):
        raise ScheduleError(f"{option} {spec!r}: expected {usage}")
    if head in ("auto", "agent"):
        return Schedule(head, text)
    if head == "every":
        return Schedule("every", text, seconds=_seconds(spec, option, arg))
    if head == "spread":
        try:
            n = int(arg)
        except ValueError:
            n = 0
        if not 1 <= n <= MAX_STEPS:
            raise ScheduleError(f"{option} {spec!r}: spread takes a positive number of frames (at most {MAX_STEPS})")
        return Schedule("spread", text, count=n)
    return Schedule("times", text, times=tuple(read_times(Path(arg), option)))


def _time_point(path: Path, where: str, value: Any) -> TimePoint:
    if isinstance(value, bool):
        value = None
    if isinstance(value, (int, float)):
        if not math.isfinite(value) or not 0 <= value <= MAX_SECONDS:
            raise ScheduleError(f"{path}: {where}: time {value!r} must be ≥ 0 seconds (and at most {MAX_SECONDS:.0f})")
        return TimePoint(int(round(float(value) * NS)), False)
    if isinstance(value, str):
        v = value.strip()
        try:
            if v.endswith("ns"):
                ns = int(v[:-2].strip())
                if not 0 <= ns < 2**63:
                    raise ValueError
                return TimePoint(ns, True)
            return _time_point(path, where, float(v[:-1] if v.endswith("s") else v))
        except ValueError:
            pass
    raise ScheduleError(f"{path}: {where}: {value!r} is not a time (seconds from the start, "
                        "or an absolute bag time like 1585866235112411371ns)")


def read_times(path: Path, option: str = "--steps") -> list[TimePoint]:
    """The times listed in a text, TOML or JSON file."""
    text = read_user_text(path, f"times file (from {option} times:{path})", ScheduleError)
    doc: Any = None
    if path.suffix.lower() == ".toml":
        try:
            doc = tomllib.loads(text)
        except (tomllib.TOMLDecodeError, RecursionError) as e:
            raise ScheduleError(f"{path}: not valid TOML ({e})") from None
    elif path.suffix.lower() == ".json":
        try:
            doc = json.loads(text)
        except (ValueError, RecursionError) as e:
            raise ScheduleError(f"{path}: not valid JSON ({e})") from None
    if doc is None:
        points = []
        for n, line in enumerate(text.splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if line:
                points.append(_time_point(path, f"line {n}", line))
    else:
        points = _structured(path, doc)
    if not points:
        raise ScheduleError(f"{path}: lists no times")
    return points


def _structured(path: Path, doc: Any) -> list[TimePoint]:
    if isinstance(doc, list):
        items: Any = doc
    elif isinstance(doc, dict) and "times" in doc:
        items = doc["times"]
    elif isinstance(doc, dict) and isinstance(doc.get("steps"), list):
        items = []
        for i, st in enumerate(doc["steps"]):
            if not isinstance(st, dict) or "time" not in st:
                raise ScheduleError(f"{path}: steps[{i}] has no 'time'")
            items.append(st["time"])
    else:
        raise ScheduleError(f"{path}: expected a 'times' list or [[steps]] entries with a 'time'")
    if not isinstance(items, list):
        raise ScheduleError(f"{path}: 'times' must be a list")
    return [_time_point(path, f"time {i + 1}", v) for i, v in enumerate(items)]


def nearest(stamps: Sequence[int], t: int) -> int:
    """Index of the stamp nearest `t` in sorted `stamps` (the earlier one on a tie)."""
    i = bisect.bisect_left(stamps, t)
    if i <= 0:
        return 0
    if i >= len(stamps):
        return len(stamps) - 1
    return i - 1 if t - stamps[i - 1] <= stamps[i] - t else i


def pick(stamps: Sequence[int], targets: Sequence[int],
         slack_ns: int | None = None) -> tuple[list[int], int]:
    """(indices of the frames nearest each target, deduplicated and in time order; how
    many targets were skipped for lying more than `slack_ns` outside the stamps)."""
    if not stamps:
        return [], len(targets)
    chosen: set[int] = set()
    skipped = 0
    for t in targets:
        if slack_ns is not None and (t < stamps[0] - slack_ns or t > stamps[-1] + slack_ns):
            skipped += 1
            continue
        chosen.add(nearest(stamps, t))
    return sorted(chosen), skipped

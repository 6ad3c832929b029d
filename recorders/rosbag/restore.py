"""Lossless re-import: an owmm log that ROS tools copied becomes the same episode again.

`rosbags-convert` and `ros2 bag` keep messages, not MCAP metadata. A contract 1.1 log
repeats its episode and result records on the latched topics /owmm/episode and
/owmm/result, and its steps are the time ranges of the /owmm/agent/step records; so a
ROS 1 bag, a rosbag2 directory (SQLite or MCAP) or the MCAP log itself holds all that
the episode was. Restoring copies every message of every contract topic back into the
step whose time range holds it, at its own log time: requests, answers, actions, plans,
targets, joint states and tf at full rate, the scene frames and the records with their
ground truth. Nothing is sampled, so a replay of the restored log scores as the
original did.

ROS 2 messages whose embedded definition is the contract's are copied byte for byte;
ROS 1 messages (rosbags-convert adds `seq` to every header) are decoded with the bag's
definitions and rebuilt field by field as the ROS 2 type. Topics outside the contract
are listed as ignored, never dropped silently.
"""

from __future__ import annotations

import bisect
import dataclasses
import json
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader

from owmm_logs import contract, rosmsg
from owmm_logs.episode import EpisodeInfo
from owmm_logs.reader import record_of_message
from owmm_logs.writer import EpisodeWriter
from recorders.rosbag.bag import Bag
from recorders.rosbag.errors import ConvertError

# Every topic the contract names, with its type: what a restore keeps.
KNOWN_TOPICS: dict[str, str] = {**{t: s.type for t, s in contract.TOPICS.items()}, **contract.REPLAY_TOPICS}
_STRING = "std_msgs/msg/String"
_RECORD_NAMES = {topic: name for name, topic in contract.RECORD_TOPICS.items()}


@dataclass
class Source:
    """What makes a recording an owmm log: its episode record (and result, if any)."""
    episode: dict[str, str]
    result: dict[str, str] | None
    records_from: str                 # "metadata" (an MCAP log) | "topics"


@dataclass
class RestoreStats:
    steps: int = 0
    scene_frames: int = 0
    messages: Counter[str] = field(default_factory=Counter)          # topic → messages kept
    outside_steps: Counter[str] = field(default_factory=Counter)     # per-step topic → messages in no step
    undecodable: Counter[str] = field(default_factory=Counter)       # topic → messages that do not decode
    ignored: dict[str, str] = field(default_factory=dict)            # topic → why it was left out
    warnings: list[str] = field(default_factory=list)


def _mcap_records(paths: list[Path]) -> dict[str, dict[str, str]]:
    """The owmm metadata records of MCAP inputs (an owmm log given as it is)."""
    out: dict[str, dict[str, str]] = {}
    for p in paths:
        if p.suffix != ".mcap" or not p.is_file():
            continue
        try:
            with open(p, "rb") as f:
                for m in make_reader(f).iter_metadata():
                    if m.name in contract.RECORD_TOPICS:
                        out.setdefault(m.name, dict(m.metadata))
        except (McapError, OSError, ValueError, EOFError):
            continue        # no readable summary: the topics may still say what it is
    return out


def _storage_paths(bag: Bag) -> list[Path]:
    files: list[Path] = []
    for p in bag.paths:
        files.extend(sorted(p.glob("*.mcap")) if p.is_dir() else [p])
    return files


def find_source(bag: Bag) -> Source | None:
    """The owmm episode a recording holds, or None when it is not an owmm log."""
    records = _mcap_records(_storage_paths(bag))
    if contract.EPISODE_METADATA in records:
        return Source(records[contract.EPISODE_METADATA], records.get(contract.RESULT_METADATA), "metadata")
    if contract.EPISODE_TOPIC not in bag.topics:
        return None
    found: dict[str, dict[str, str]] = {}
    conns = [c for t in contract.RECORD_TOPICS.values() for c in bag.topics.get(t, ()) if c.msgtype == _STRING]
    for conn, _t, raw in bag.messages(conns):
        rec = record_of_message(_cdr(bag, conn, raw))
        if rec is not None:
            found[_RECORD_NAMES[conn.topic]] = rec          # the last one of each counts
    if contract.EPISODE_METADATA not in found:
        return None
    return Source(found[contract.EPISODE_METADATA], found.get(contract.RESULT_METADATA), "topics")


def _ros2(msg: Any) -> Any:
    """The ROS 2 type-store message of a decoded bag message of the same type name,
    field by field (fields the ROS 2 type lacks, as ROS 1 `Header.seq`, are dropped)."""
    cls = rosmsg.store_class(msg.__msgtype__)
    kw = {}
    for f in dataclasses.fields(cls):
        if f.name.startswith("__"):
            continue
        v = getattr(msg, f.name) if hasattr(msg, f.name) else getattr(msg, f.name.upper())
        kw[f.name] = _value(v)
    return cls(**kw)


def _value(v: Any) -> Any:
    if hasattr(v, "__msgtype__"):
        return _ros2(v)
    if isinstance(v, list):
        return [_value(x) for x in v]
    return v


def _cdr(bag: Bag, conn: Any, raw: bytes) -> bytes:
    """The contract's ROS 2 CDR bytes of one bag message of `conn`."""
    if not bag.ros1 and _native(conn):
        return bytes(raw)
    try:
        return bytes(rosmsg.serialize(_ros2(bag.deserialize(raw, conn.msgtype)), conn.msgtype))
    except (AttributeError, TypeError, KeyError) as e:
        raise ValueError(f"{conn.msgtype} does not map onto the ROS 2 type ({type(e).__name__}: {e})") from None


def _native(conn: Any) -> bool:
    """Whether a ROS 2 connection's embedded definition is the contract's own (then its
    CDR bytes are the contract's bytes)."""
    return _is_contract_definition(conn.msgtype, getattr(getattr(conn, "msgdef", None), "data", "") or "")


@cache
def _is_contract_definition(msgtype: str, text: str) -> bool:
    try:
        want = rosmsg.message_definition(msgtype)
    except KeyError:
        return False
    return text.strip() == want.strip()


def _step_ranges(bag: Bag, warnings: list[str]) -> list[tuple[int, int]]:
    """The [start_ns, end_ns] of every step record, in time order."""
    ranges: list[tuple[int, int]] = []
    bad = 0
    conns = [c for c in bag.topics.get(contract.STEP, ()) if c.msgtype == _STRING]
    for conn, _t, raw in bag.messages(conns):
        try:
            rec = json.loads(bag.deserialize(raw, conn.msgtype).data)
            ranges.append((int(rec["start_ns"]), int(rec["end_ns"])))
        except (ValueError, KeyError, TypeError):
            bad += 1
    if bad:
        warnings.append(f"{bad} malformed step record(s) on {contract.STEP}: their messages are left out")
    ranges.sort()
    for (a0, a1), (b0, b1) in zip(ranges, ranges[1:]):
        if b0 <= a1:
            raise ConvertError(f"{bag.label}: step records overlap ({a0}…{a1} and {b0}…{b1} ns): "
                               "not a well-formed owmm log")
    return ranges


def select_topics(bag: Bag) -> tuple[dict[str, str], dict[str, str]]:
    """(topic → type of the topics a restore copies, topic → why one is left out)."""
    keep: dict[str, str] = {}
    ignored: dict[str, str] = {}
    for topic, conns in sorted(bag.topics.items()):
        want = KNOWN_TOPICS.get(topic)
        have = conns[0].msgtype
        if topic in _RECORD_NAMES:
            continue                      # the writer writes the records itself
        if want is None:
            ignored[topic] = f"{have}: not a topic of the owmm log contract"
        elif have != want:
            ignored[topic] = f"is {have}, the contract says {want}"
        else:
            keep[topic] = want
    return keep, ignored


def _units(bag: Bag, keep: dict[str, str], ranges: list[tuple[int, int]], stats: RestoreStats
           ) -> Iterator[tuple[list[tuple[str, int, bytes]], tuple[int, int] | None]]:
    """(messages, step range) units in file order: episode-level messages between steps
    (range None), and each step's messages with its record last."""
    starts = [a for a, _ in ranges]
    per_step = {t for t, s in contract.TOPICS.items() if s.per_step} | set(contract.REPLAY_TOPICS)
    loose: list[tuple[str, int, bytes]] = []
    step: list[tuple[str, int, bytes]] = []
    current: int | None = None
    for conn, t, raw in bag.messages(bag.connections(list(keep))):
        k = bisect.bisect_right(starts, t) - 1
        inside = k >= 0 and t <= ranges[k][1]
        if current is not None and (not inside or k != current):
            yield _record_last(step), ranges[current]
            step, current = [], None
        try:
            data = _cdr(bag, conn, raw)
        except ValueError:
            stats.undecodable[conn.topic] += 1
            continue
        if inside:
            if current is None:
                if loose:
                    yield loose, None
                    loose = []
                current = k
            step.append((conn.topic, t, data))
        elif conn.topic in per_step:
            stats.outside_steps[conn.topic] += 1
        else:
            loose.append((conn.topic, t, data))
    if current is not None:
        yield _record_last(step), ranges[current]
    if loose:
        yield loose, None


def _record_last(msgs: list[tuple[str, int, bytes]]) -> list[tuple[str, int, bytes]]:
    """A step's record goes last even where the bag ordered a same-time message after it."""
    return [m for m in msgs if m[0] != contract.STEP] + [m for m in msgs if m[0] == contract.STEP]


def restore(bag: Bag, source: Source, out: Path, advance: Callable[[int], None]) -> tuple[EpisodeInfo, RestoreStats]:
    """Write the episode `source` describes, from the messages of `bag`, to `out`."""
    try:
        info = EpisodeInfo.from_metadata(source.episode)
    except (KeyError, ValueError) as e:
        raise ConvertError(f"{bag.label}: malformed owmm.episode record ({e})") from None
    stats = RestoreStats()
    keep, stats.ignored = select_topics(bag)
    ranges = _step_ranges(bag, stats.warnings)
    with EpisodeWriter(out, info) as w:
        for topic, typename in keep.items():
            if topic not in contract.TOPICS:
                w.register_topic(topic, typename)
        _copy_units(w, bag, keep, ranges, stats, advance)
        stats.scene_frames = stats.messages[contract.SCENE_IMAGES]
        res = source.result
        if res is not None:
            _restore_result(w, bag, res)
    _warn_left_out(stats)
    if res is not None and res.get("steps", str(stats.steps)) != str(stats.steps):
        stats.warnings.append(f"the result record counts {res['steps']} step(s); {stats.steps} were restored")
    return info, stats


def _copy_units(w: EpisodeWriter, bag: Bag, keep: dict[str, str], ranges: list[tuple[int, int]],
                stats: RestoreStats, advance: Callable[[int], None]) -> None:
    """Copy the bag's messages unit by unit: each step with its record, and what lies between
    steps; a step whose record was malformed is left out."""
    for msgs, span in _units(bag, keep, ranges, stats):
        has_record = any(m[0] == contract.STEP for m in msgs)
        if span is not None and not has_record:    # its record was malformed: not a step
            stats.outside_steps.update(m[0] for m in msgs)
            continue
        w.copy_messages(msgs, span)
        stats.messages.update(m[0] for m in msgs)
        if span is not None:
            stats.steps += 1
            advance(1)


def _restore_result(w: EpisodeWriter, bag: Bag, res: dict[str, str]) -> None:
    """The episode's result, from the bag's owmm.result record."""
    try:
        metrics = json.loads(res.get("metrics") or "{}")
        extra = json.loads(res.get("extra") or "{}")
    except ValueError as e:
        raise ConvertError(f"{bag.label}: malformed owmm.result record ({e})") from None
    w.set_result(res.get("outcome", "unknown"), reason=res.get("reason", ""), metrics=metrics,
                 **(extra if isinstance(extra, dict) else {}))


def _warn_left_out(stats: RestoreStats) -> None:
    """Warnings naming the messages left out: undecodable ones, and those outside every step."""
    if stats.undecodable:
        stats.warnings.append("undecodable message(s) left out: " + ", ".join(
            f"{t} ×{n}" for t, n in sorted(stats.undecodable.items())))
    if stats.outside_steps:
        detail = ", ".join(f"{t} ×{n}" for t, n in sorted(stats.outside_steps.items()))
        stats.warnings.append(f"{sum(stats.outside_steps.values())} message(s) lie in no step's time range "
                              f"and are left out ({detail})")

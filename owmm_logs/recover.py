"""`owmm recover`: salvage every complete step of a truncated or footer-less log.

The writer commits a step as whole chunks with its step record last, so a file cut at
any byte holds a prefix of complete records. We stream records until the first one that
does not read (a cut or damaged chunk), keep the preamble and every step whose record
arrived, and write them to a new, fully indexed file. The report says exactly what was
lost: the bytes after the last good record and the messages of the step in progress.
"""

from __future__ import annotations

import json
import logging
import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from owmm_logs import contract, rosmsg
from owmm_logs.episode import EpisodeInfo
from owmm_logs.errors import CorruptLogError, NotAnMcapError, NotRos2ProfileError
from owmm_logs.files import atomic_output, refuse_output
from owmm_logs.reader import MAGIC, existing_file, record_of_message
from owmm_logs.writer import EpisodeWriter

logger = logging.getLogger(__name__)


@dataclass
class RecoveryReport:
    source: str
    output: str
    source_bytes: int
    readable_bytes: int               # the prefix made of complete records
    had_footer: bool
    stop_reason: str                  # why reading stopped ("end of file" on a complete file)
    steps_kept: int
    messages_kept: int
    lost_messages: dict[str, int] = field(default_factory=dict)   # topic → count (incomplete steps)
    had_result: bool = False
    damaged_chunks: int = 0           # unreadable chunks skipped (damage inside an indexed file)
    steps_lost: int = 0               # steps with a record but an unreadable part
    preamble_lost: list[str] = field(default_factory=list)   # required once-per-episode topics not salvaged

    @property
    def lost_bytes(self) -> int:
        return self.source_bytes - self.readable_bytes

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "lost_bytes": self.lost_bytes}

    def lines(self) -> list[str]:
        lost = sum(self.lost_messages.values())
        out = [f"recovered {self.steps_kept} complete step(s), {self.messages_kept} message(s) → {self.output}",
               f"read {self.readable_bytes} of {self.source_bytes} bytes ({self.lost_bytes} lost: {self.stop_reason})"]
        if self.damaged_chunks:
            out.append(f"skipped {self.damaged_chunks} damaged chunk(s); {self.steps_lost} step(s) with an "
                       "unreadable part were dropped")
        if self.preamble_lost:
            out.append(f"the episode preamble was lost (damaged): the output lacks {', '.join(self.preamble_lost)}, "
                       "which every step's request refers to, so it cannot be replayed as logged and "
                       "`owmm check` reports it")
        if lost:
            detail = ", ".join(f"{t} ×{n}" for t, n in sorted(self.lost_messages.items()))
            out.append(f"lost {lost} message(s) of incomplete steps ({detail})")
        elif not self.damaged_chunks and not self.preamble_lost:
            out.append("no message of a complete step was lost")
        if self.steps_kept == 0:
            out.append("no complete step could be salvaged: the output holds no step")
        if not self.had_result:
            out.append("the episode result was not recorded; the output's result says 'truncated'")
        return out


class _Tell:
    """A file wrapper that counts the bytes read, so that the offset after each record
    is known. Deliberately not an io.RawIOBase: StreamReader would add a buffer."""

    def __init__(self, f: Any) -> None:
        self._f = f
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        self.pos += len(data)
        return data


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str], *, overwrite: bool = False) -> RecoveryReport:
    """Salvage `src` into the new log `dst` (written beside it and renamed when complete;
    an existing `dst` is replaced only with `overwrite`, the input never)."""
    p = existing_file(src)
    size = p.stat().st_size
    if Path(dst).resolve() == p.resolve():
        raise CorruptLogError(p, "recover writes a new file; give an output path other than the input")
    if Path(dst).is_dir():
        raise CorruptLogError(dst, "is a directory; give the path of the file to write")
    refuse_output(Path(dst), inputs=(p,), overwrite=overwrite, what="recovered log")
    with atomic_output(Path(dst), overwrite=overwrite) as tmp:
        report = _recover(p, size, tmp)
    report.output = str(dst)
    return report


def _recover(p: Path, size: int, dst: Path) -> RecoveryReport:
    with open(p, "rb") as f:
        head = f.read(len(MAGIC))
        if len(head) < len(MAGIC) or head != MAGIC:
            raise NotAnMcapError(p, "empty file" if size == 0 else
                                 ("truncated inside the MCAP magic: nothing to recover"
                                  if MAGIC.startswith(head) else "not an MCAP file (bad magic bytes)"))
        f.seek(0)
        counter = _Tell(f)
        reader = StreamReader(counter, skip_magic=False, emit_chunks=True, validate_crcs=True)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        metadata: dict[str, dict[str, str]] = {}
        topic_records: dict[str, dict[str, str]] = {}   # the same records, from their latched topics
        profile: str | None = None
        units: list[tuple[list[tuple[str, int, bytes]], dict[str, Any] | None]] = []
        current: list[tuple[str, int, bytes]] = []
        readable = len(MAGIC)
        had_footer = False
        stop_reason = "end of file"
        lost: Counter[str] = Counter()
        damaged = False           # the streamed prefix ended on an unreadable chunk
        damaged_ranges: list[tuple[int, int]] = []   # log-time spans of unreadable chunks
        damaged_chunks = 0
        steps_lost = 0
        missing_steps: list[int] = []

        def take(rec: Any) -> None:
            nonlocal current, steps_lost
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                if ch is None:
                    return
                if ch.topic in _RECORD_NAMES:  # rewritten by the writer from the records
                    record_msg = record_of_message(rec.data)
                    if record_msg is not None:
                        topic_records[_RECORD_NAMES[ch.topic]] = record_msg
                    return
                current.append((ch.topic, rec.log_time, rec.data))
                if ch.topic == contract.STEP:
                    record = _step_record(rec.data)
                    if record is None or any(a <= record["end_ns"] and record["start_ns"] <= b
                                             for a, b in damaged_ranges):
                        # Part of this step is unreadable (or its record is): it is not complete.
                        keep = [m for m in current if m[0] in _PREAMBLE_TOPICS] if not units else []
                        lost.update(m[0] for m in current if m not in keep)
                        steps_lost += 1
                        if record is not None and isinstance(record.get("index"), int):
                            missing_steps.append(record["index"])
                        current = keep
                        return
                    inside = [m for m in current if m[0] in _PREAMBLE_TOPICS
                              or record["start_ns"] <= m[1] <= record["end_ns"]]
                    # Messages outside the step's time range belong to a step whose record was lost.
                    lost.update(m[0] for m in current if m[0] not in _PREAMBLE_TOPICS
                                and not record["start_ns"] <= m[1] <= record["end_ns"])
                    units.append((inside, record))
                    current = []

        records = reader.records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except Exception as e:  # noqa: BLE001 - any failure marks the end of the good prefix
                stop_reason = _why(e, counter.pos, size)
                break
            if profile is None:
                profile = getattr(rec, "profile", None)
                if profile is not None and profile != contract.PROFILE:
                    raise NotRos2ProfileError(p, f"MCAP profile is {profile!r}, not 'ros2'")
            if isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except Exception as e:  # noqa: BLE001 - a damaged chunk ends the good prefix
                    stop_reason = f"damaged chunk ({type(e).__name__})"
                    damaged = True
                    damaged_ranges.append((rec.message_start_time, rec.message_end_time))
                    break
                for r in inner:
                    take(r)
            elif isinstance(rec, Metadata):
                metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Footer):
                had_footer = True
            else:
                take(rec)
            readable = counter.pos
            if had_footer:
                readable = size
                break

        if not had_footer and stop_reason != "end of file":
            # Damage in the middle of a file whose index survived: read on, chunk by chunk,
            # skipping only what is unreadable.
            rest = _chunks_after(f, readable)
            if rest is None:
                damaged_chunks = 1 if damaged else 0
            else:
                summary_md, chunks = rest
                for name, md in summary_md.items():
                    metadata.setdefault(name, md)
                unreadable = 0
                for length, span, chunk_records in chunks:
                    if chunk_records is None:
                        damaged_chunks += 1
                        damaged_ranges.append(span)
                        unreadable += length
                        continue
                    for r in chunk_records:
                        take(r)
                readable = size - unreadable
                stop_reason = (f"{damaged_chunks} damaged chunk(s) skipped through the index"
                               if damaged_chunks else stop_reason)

    for name, rec in topic_records.items():   # metadata lost or never written (a ROS tool's copy)
        metadata.setdefault(name, rec)
    md = metadata.get(contract.EPISODE_METADATA)
    if md is None:
        if stop_reason == "end of file" and not damaged_chunks:
            raise CorruptLogError(p, "not an owmm episode log (no owmm.episode metadata or topic) and not damaged: "
                                     "nothing to recover; `owmm convert` turns a rosbag into an episode log")
        raise CorruptLogError(p, "no owmm.episode metadata or topic before the damage: nothing identifies the episode")
    try:
        info = EpisodeInfo.from_metadata(md)
    except (KeyError, ValueError) as e:
        raise CorruptLogError(p, f"malformed owmm.episode metadata ({e})") from None

    # The first unit holds the preamble and step 0: split the latched preamble topics off.
    preamble_topics = _PREAMBLE_TOPICS
    preamble_kept: set[str] = set()
    kept = 0
    with EpisodeWriter(dst, info) as w:
        for ch in channels.values():
            schema = schemas.get(ch.schema_id)
            if schema is not None and ch.topic not in contract.TOPICS:
                w.register_topic(ch.topic, schema.name)
        steps_kept = 0
        for i, (msgs, record) in enumerate(units):
            if i == 0:
                pre = [m for m in msgs if m[0] in preamble_topics]
                msgs = [m for m in msgs if m[0] not in preamble_topics]
                if pre:
                    w.copy_messages(pre)
                    kept += len(pre)
                    preamble_kept.update(m[0] for m in pre)
            if record is None:
                continue
            w.copy_messages(msgs, (int(record["start_ns"]), int(record["end_ns"])))
            kept += len(msgs)
            steps_kept += 1
        # Nothing but preamble before the cut: keep the scene frames all the same.
        leftovers = current
        if not units:
            pre = [m for m in current if m[0] in preamble_topics]
            if pre:
                w.copy_messages(pre)
                kept += len(pre)
                preamble_kept.update(m[0] for m in pre)
            leftovers = [m for m in current if m[0] not in preamble_topics]
        lost.update(m[0] for m in leftovers)
        res = metadata.get(contract.RESULT_METADATA)
        missing_steps = _missing(units, missing_steps, metadata, bool(damaged_chunks))
        steps_lost = len(missing_steps)
        gaps = {"missing_steps": missing_steps} if missing_steps else {}
        if res is not None:
            w.set_result(res.get("outcome", "unknown"), reason=res.get("reason", ""),
                         metrics=json.loads(res.get("metrics") or "{}"),
                         **{**json.loads(res.get("extra") or "{}"), **gaps})
        else:
            w.set_result("truncated", reason=f"recovered {steps_kept} complete step(s) of a truncated log; "
                                             f"{sum(lost.values())} message(s) of incomplete steps lost", **gaps)
    has_agent = any(ch.topic == contract.REQUEST for ch in channels.values()) or any(
        m[0] == contract.REQUEST for msgs, _ in units for m in msgs)
    preamble_lost = sorted(t for t in contract.required_topics(info.source, has_agent)
                           if t in _PREAMBLE_TOPICS and t not in preamble_kept)
    report = RecoveryReport(str(p), str(dst), size, readable, had_footer, stop_reason, steps_kept, kept,
                            dict(sorted(lost.items())), res is not None, damaged_chunks, steps_lost, preamble_lost)
    logger.info("%s → %s: %d step(s) kept, %d byte(s) lost (%s), %d damaged chunk(s)", report.source,
                report.output, steps_kept, report.lost_bytes, stop_reason, damaged_chunks)
    return report


_PREAMBLE_TOPICS = frozenset(t for t, spec in contract.TOPICS.items() if not spec.per_step)
_RECORD_NAMES = {topic: name for name, topic in contract.RECORD_TOPICS.items()}


def _missing(units: list[tuple[Any, dict[str, Any] | None]], dropped: list[int],
             metadata: dict[str, dict[str, str]], damaged: bool) -> list[int]:
    """Indexes of the steps lost inside the kept range (or, when the file's own step index
    survived, anywhere): a damaged chunk may have held a step record itself."""
    kept = {rec["index"] for _, rec in units if rec and isinstance(rec.get("index"), int)}
    missing = set(dropped)
    if damaged:
        try:
            total = len(json.loads(metadata[contract.INDEX_METADATA]["steps"]))
        except (KeyError, ValueError, TypeError):
            total = max(kept) + 1 if kept else 0
        missing |= set(range(total)) - kept
    return sorted(missing - kept)


def _step_record(data: bytes) -> dict[str, Any] | None:
    """A step record with integer start/end stamps, or None when it is malformed."""
    try:
        record = json.loads(rosmsg.deserialize(data, "std_msgs/msg/String").data)
        record["start_ns"], record["end_ns"] = int(record["start_ns"]), int(record["end_ns"])
    except Exception:  # noqa: BLE001 - any malformation makes the step incomplete
        return None
    return record if isinstance(record, dict) else None


def _chunks_after(f: Any, offset: int
                  ) -> tuple[dict[str, dict[str, str]], list[tuple[int, tuple[int, int], list[Any] | None]]] | None:
    """With an intact footer and summary: (metadata, (length, log-time span, records — None
    for a damaged chunk) of each chunk from `offset` on). None when the index is unreadable."""
    try:
        f.seek(0)
        reader = SeekingReader(f)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except Exception:  # noqa: BLE001 - no usable index: the prefix is all there is
        return None
    if summary is None:
        return None
    out: list[tuple[int, tuple[int, int], list[Any] | None]] = []
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if ci.chunk_start_offset + ci.chunk_length <= offset:
            continue
        try:
            f.seek(ci.chunk_start_offset + 1 + 8)
            records = breakup_chunk(Chunk.read(ReadDataStream(f)), validate_crc=True)
        except Exception:  # noqa: BLE001 - this chunk is damaged; the next may not be
            records = None
        out.append((ci.chunk_length, (ci.message_start_time, ci.message_end_time), records))
    return metadata, out


def _why(e: BaseException, pos: int, size: int) -> str:
    if pos >= size:
        return f"file ends inside a record at byte {size}"
    return f"unreadable record near byte {pos} ({type(e).__name__})"

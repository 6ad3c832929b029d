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
from typing import Any, BinaryIO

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


_Msg = tuple[str, int, bytes]            # (topic, log time, serialised data), as EpisodeWriter copies it
_StepRecord = dict[str, Any]             # an owmm.step/1 record with integer start_ns / end_ns
_Unit = tuple[list[_Msg], _StepRecord | None]   # a complete step: its messages and its record


@dataclass
class _Salvage:
    """What has been read so far: definitions, metadata, complete steps, the step in progress, the losses."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    topic_records: dict[str, dict[str, str]] = field(default_factory=dict)   # the same records, from their latched topics
    units: list[_Unit] = field(default_factory=list)
    current: list[_Msg] = field(default_factory=list)    # messages of the step whose record has not arrived
    lost: Counter[str] = field(default_factory=Counter)
    damaged_ranges: list[tuple[int, int]] = field(default_factory=list)   # log-time spans of unreadable chunks
    missing_steps: list[int] = field(default_factory=list)              # indexes of steps dropped as incomplete

    def take(self, rec: Any) -> None:
        """Add one record from inside or outside a chunk (other kinds are ignored)."""
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self.channels[rec.id] = rec
        elif isinstance(rec, Message):
            self._take_message(rec)

    def _take_message(self, rec: Message) -> None:
        """File a message under the step in progress; a step record closes that step."""
        ch = self.channels.get(rec.channel_id)
        if ch is None:
            return
        if ch.topic in _RECORD_NAMES:  # rewritten by the writer from the records
            record_msg = record_of_message(rec.data)
            if record_msg is not None:
                self.topic_records[_RECORD_NAMES[ch.topic]] = record_msg
            return
        self.current.append((ch.topic, rec.log_time, rec.data))
        if ch.topic == contract.STEP:
            record = _step_record(rec.data)
            if record is None or self._touches_damage(record):
                self._drop_step(record)
            else:
                self._keep_step(record)

    def _touches_damage(self, record: _StepRecord) -> bool:
        """Whether the step's time range overlaps an unreadable chunk."""
        return any(a <= record["end_ns"] and record["start_ns"] <= b for a, b in self.damaged_ranges)

    def _drop_step(self, record: _StepRecord | None) -> None:
        """Drop the step in progress as incomplete, noting its index and what it loses."""
        # Part of this step is unreadable (or its record is). Before the first complete step the
        # preamble messages stay for the next one.
        keep = [m for m in self.current if m[0] in _PREAMBLE_TOPICS] if not self.units else []
        self.lost.update(m[0] for m in self.current if m not in keep)
        if record is not None and isinstance(record.get("index"), int):
            self.missing_steps.append(record["index"])
        self.current = keep

    def _keep_step(self, record: _StepRecord) -> None:
        """Close the step in progress as a complete unit of the messages inside its time range."""
        # Messages outside the step's range belong to a step whose record was lost; the preamble
        # topics always stay.
        def inside(m: _Msg) -> bool:
            """Whether `m` belongs to the step: a preamble topic or inside its time range."""
            return m[0] in _PREAMBLE_TOPICS or record["start_ns"] <= m[1] <= record["end_ns"]
        self.lost.update(m[0] for m in self.current if not inside(m))
        self.units.append(([m for m in self.current if inside(m)], record))
        self.current = []

    def adopt_topic_records(self) -> None:
        """Metadata records lost or never written (a ROS tool's copy) come from their topics."""
        for name, record in self.topic_records.items():
            self.metadata.setdefault(name, record)


@dataclass
class _Prefix:
    """How far the streamed pass got: the offset after the last good record and why it stopped."""

    readable: int
    had_footer: bool = False
    stop_reason: str = "end of file"
    damaged: bool = False          # it ended on an unreadable chunk

    @property
    def index_may_help(self) -> bool:
        """Damage before the footer: the summary, when intact, lists the chunks after it."""
        return not self.had_footer and self.stop_reason != "end of file"


@dataclass
class _Written:
    """What the recovered log holds."""

    messages: int = 0
    steps: int = 0
    preamble: set[str] = field(default_factory=set)   # the preamble topics copied


def _recover(p: Path, size: int, dst: Path) -> RecoveryReport:
    """Salvage the log `p` (of `size` bytes) into `dst`: read the good prefix, read on past
    damage through the index, then write every complete step (see the module doc)."""
    salvage = _Salvage()
    with open(p, "rb") as f:
        _check_magic(f, p, size)
        f.seek(0)
        prefix = _stream_prefix(f, p, size, salvage)
        damaged_chunks = _read_past_damage(f, size, salvage, prefix) if prefix.index_may_help else 0
    salvage.adopt_topic_records()
    info = _episode_info(p, salvage.metadata, undamaged=prefix.stop_reason == "end of file" and not damaged_chunks)
    written, missing_steps = _write_recovered(dst, info, salvage, damaged_chunks)
    report = RecoveryReport(str(p), str(dst), size, prefix.readable, prefix.had_footer, prefix.stop_reason,
                            written.steps, written.messages, dict(sorted(salvage.lost.items())),
                            contract.RESULT_METADATA in salvage.metadata, damaged_chunks, len(missing_steps),
                            _preamble_lost(info, salvage, written.preamble))
    logger.info("%s → %s: %d step(s) kept, %d byte(s) lost (%s), %d damaged chunk(s)", report.source,
                report.output, written.steps, report.lost_bytes, prefix.stop_reason, damaged_chunks)
    return report


def _check_magic(f: BinaryIO, p: Path, size: int) -> None:
    """Raise NotAnMcapError, saying why, unless the file starts with the MCAP magic."""
    head = f.read(len(MAGIC))
    if len(head) < len(MAGIC) or head != MAGIC:
        raise NotAnMcapError(p, "empty file" if size == 0 else
                             ("truncated inside the MCAP magic: nothing to recover"
                              if MAGIC.startswith(head) else "not an MCAP file (bad magic bytes)"))


def _stream_prefix(f: BinaryIO, p: Path, size: int, salvage: _Salvage) -> _Prefix:
    """Stream records into `salvage` up to the first unreadable one (a cut, a damaged chunk) or the footer."""
    # The stream reads `f` itself (an io.BufferedReader is not wrapped in another buffer),
    # so f.tell() is the offset after the last record read.
    records = StreamReader(f, skip_magic=False, emit_chunks=True, validate_crcs=True).records
    prefix = _Prefix(len(MAGIC))
    profile: str | None = None
    while True:
        try:
            rec = next(records)
        except StopIteration:
            break
        except Exception as e:  # noqa: BLE001 - any failure marks the end of the good prefix
            prefix.stop_reason = _why(e, f.tell(), size)
            break
        if profile is None:
            profile = getattr(rec, "profile", None)
            _check_profile(p, profile)
        if not _take_streamed(rec, salvage, prefix):
            break
        prefix.readable = size if prefix.had_footer else f.tell()
        if prefix.had_footer:
            break
    return prefix


def _check_profile(p: Path, profile: str | None) -> None:
    """Raise NotRos2ProfileError for a header whose profile is not ros2."""
    if profile is not None and profile != contract.PROFILE:
        raise NotRos2ProfileError(p, f"MCAP profile is {profile!r}, not 'ros2'")


def _take_streamed(rec: Any, salvage: _Salvage, prefix: _Prefix) -> bool:
    """Add one top-level record; False when it is a chunk that does not read (the prefix ends)."""
    if isinstance(rec, Chunk):
        return _take_chunk(rec, salvage, prefix)
    if isinstance(rec, Metadata):
        salvage.metadata[rec.name] = dict(rec.metadata)
    elif isinstance(rec, Footer):
        prefix.had_footer = True
    else:
        salvage.take(rec)
    return True


def _take_chunk(chunk: Chunk, salvage: _Salvage, prefix: _Prefix) -> bool:
    """Add the records of a chunk; False (the damage noted in `prefix`) when it does not read."""
    try:
        inner = breakup_chunk(chunk, validate_crc=True)
    except Exception as e:  # noqa: BLE001 - a damaged chunk ends the good prefix
        prefix.stop_reason = f"damaged chunk ({type(e).__name__})"
        prefix.damaged = True
        salvage.damaged_ranges.append((chunk.message_start_time, chunk.message_end_time))
        return False
    for r in inner:
        salvage.take(r)
    return True


def _read_past_damage(f: BinaryIO, size: int, salvage: _Salvage, prefix: _Prefix) -> int:
    """Read the chunks after the prefix through an intact index; returns how many were damaged."""
    # Damage in the middle of a file whose index survived: read on, chunk by chunk, skipping
    # only what is unreadable (`prefix` then says how many bytes read and why it stopped).
    rest = _chunks_after(f, prefix.readable)
    if rest is None:
        return 1 if prefix.damaged else 0
    summary_md, chunks = rest
    for name, md in summary_md.items():
        salvage.metadata.setdefault(name, md)
    damaged_chunks = 0
    unreadable = 0
    for length, span, chunk_records in chunks:
        if chunk_records is None:
            damaged_chunks += 1
            salvage.damaged_ranges.append(span)
            unreadable += length
            continue
        for r in chunk_records:
            salvage.take(r)
    prefix.readable = size - unreadable
    if damaged_chunks:
        prefix.stop_reason = f"{damaged_chunks} damaged chunk(s) skipped through the index"
    return damaged_chunks


def _episode_info(p: Path, metadata: dict[str, dict[str, str]], *, undamaged: bool) -> EpisodeInfo:
    """The episode's identity from its owmm.episode record (CorruptLogError: none, or malformed)."""
    md = metadata.get(contract.EPISODE_METADATA)
    if md is None:
        if undamaged:
            raise CorruptLogError(p, "not an owmm episode log (no owmm.episode metadata or topic) and not damaged: "
                                     "nothing to recover; `owmm convert` turns a rosbag into an episode log")
        raise CorruptLogError(p, "no owmm.episode metadata or topic before the damage: nothing identifies the episode")
    try:
        return EpisodeInfo.from_metadata(md)
    except (KeyError, ValueError) as e:
        raise CorruptLogError(p, f"malformed owmm.episode metadata ({e})") from None


def _write_recovered(dst: Path, info: EpisodeInfo, salvage: _Salvage, damaged_chunks: int
                     ) -> tuple[_Written, list[int]]:
    """Write the salvaged preamble, steps and result to `dst`; returns what it holds and the missing steps."""
    written = _Written()
    with EpisodeWriter(dst, info) as w:
        _register_foreign_topics(w, salvage)
        _copy_units(w, salvage.units, written)
        # Nothing but preamble before the cut: keep the scene frames all the same.
        leftovers = salvage.current if salvage.units else _copy_preamble(w, salvage.current, written)
        salvage.lost.update(m[0] for m in leftovers)
        missing_steps = _missing(salvage.units, salvage.missing_steps, salvage.metadata, bool(damaged_chunks))
        _write_result(w, salvage.metadata.get(contract.RESULT_METADATA), written.steps,
                      sum(salvage.lost.values()), missing_steps)
    return written, missing_steps


def _register_foreign_topics(w: EpisodeWriter, salvage: _Salvage) -> None:
    """Declare the topics outside the contract table whose schema was read."""
    for ch in salvage.channels.values():
        schema = salvage.schemas.get(ch.schema_id)
        if schema is not None and ch.topic not in contract.TOPICS:
            w.register_topic(ch.topic, schema.name)


def _copy_preamble(w: EpisodeWriter, msgs: list[_Msg], written: _Written) -> list[_Msg]:
    """Copy the latched preamble topics of `msgs` as the preamble; returns the other messages."""
    pre = [m for m in msgs if m[0] in _PREAMBLE_TOPICS]
    if pre:
        w.copy_messages(pre)
        written.messages += len(pre)
        written.preamble.update(m[0] for m in pre)
    return [m for m in msgs if m[0] not in _PREAMBLE_TOPICS]


def _copy_units(w: EpisodeWriter, units: list[_Unit], written: _Written) -> None:
    """Copy the complete steps; the first unit holds the preamble and step 0: split off."""
    for i, (msgs, record) in enumerate(units):
        if i == 0:
            msgs = _copy_preamble(w, msgs, written)
        if record is None:
            continue
        w.copy_messages(msgs, (int(record["start_ns"]), int(record["end_ns"])))
        written.messages += len(msgs)
        written.steps += 1


def _write_result(w: EpisodeWriter, res: dict[str, str] | None, steps_kept: int, lost: int,
                  missing_steps: list[int]) -> None:
    """The source's result (with the missing steps added), or 'truncated' when it was lost."""
    gaps: dict[str, Any] = {"missing_steps": missing_steps} if missing_steps else {}
    if res is not None:
        w.set_result(res.get("outcome", "unknown"), reason=res.get("reason", ""),
                     metrics=json.loads(res.get("metrics") or "{}"),
                     **{**json.loads(res.get("extra") or "{}"), **gaps})
    else:
        w.set_result("truncated", reason=f"recovered {steps_kept} complete step(s) of a truncated log; "
                                         f"{lost} message(s) of incomplete steps lost", **gaps)


def _preamble_lost(info: EpisodeInfo, salvage: _Salvage, kept: set[str]) -> list[str]:
    """The required once-per-episode topics that the recovered log lacks."""
    has_agent = any(ch.topic == contract.REQUEST for ch in salvage.channels.values()) or any(
        m[0] == contract.REQUEST for msgs, _ in salvage.units for m in msgs)
    return sorted(t for t in contract.required_topics(info.source, has_agent)
                  if t in _PREAMBLE_TOPICS and t not in kept)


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

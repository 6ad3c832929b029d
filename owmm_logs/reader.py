"""EpisodeReader: open an episode log, stream its steps, reach any step through the index.

* Opening reads only the header, the summary, the metadata records and the preamble
  chunk (scene frames, static transforms).
* Iteration streams chunk by chunk in file order: memory holds one step at a time.
* `step(k)` seeks straight to step k's chunks by its time range (from the `owmm.index`
  metadata, or, in files without one, from the step records), decoding nothing before it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk
from mcap.summary import Summary

from owmm_logs import contract, rosmsg
from owmm_logs.episode import EpisodeInfo, RawMessage, SceneFrame, Step
from owmm_logs.errors import (
    CorruptLogError,
    LogNotFoundError,
    MessageDecodeError,
    NotAnMcapError,
    NotARegularFileError,
    NotRos2ProfileError,
    StepIndexError,
    TruncatedLogError,
)
from owmm_logs.input_files import regular_file
from owmm_logs.mcap_chunks import ChunkMessage, chunk_messages
from owmm_logs.records import ResultRecord
from owmm_logs.tf import TfBuffer

MAGIC = b"\x89MCAP0\r\n"
# Episode-level (latched) topics: read once with the preamble, never part of a step, so
# that iteration and step(k) give a step exactly the same messages.
_EPISODE_TOPICS = frozenset(t for t, spec in contract.TOPICS.items() if not spec.per_step)


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    type: str
    message_encoding: str
    schema_encoding: str
    count: int
    metadata: dict[str, str]


def existing_file(path: str | os.PathLike[str]) -> Path:
    """`path` as a Path, or a LogNotFoundError saying why it is not a readable file."""
    p = Path(path)
    try:
        return regular_file(p, "an episode log (.mcap)")
    except (FileNotFoundError, NotADirectoryError):
        raise LogNotFoundError(p, "no such file") from None
    except NotARegularFileError as e:
        raise LogNotFoundError(p, e.problem) from None


def open_mcap_checked(path: str | os.PathLike[str]) -> tuple[Path, Any, SeekingReader]:
    """Open `path` as a complete MCAP file or raise a LogError naming the problem."""
    p = existing_file(path)
    size = p.stat().st_size
    if size == 0:
        raise NotAnMcapError(p, "empty file")
    f = open(p, "rb")
    try:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            if MAGIC.startswith(head):
                raise TruncatedLogError(p, f"truncated MCAP: only {size} bytes, ends inside the magic")
            raise NotAnMcapError(p, "not an MCAP file (bad magic bytes)")
        f.seek(-len(MAGIC), os.SEEK_END)
        if size < 2 * len(MAGIC) or f.read(len(MAGIC)) != MAGIC:
            raise TruncatedLogError(p, f"truncated MCAP: {size} bytes and no footer; "
                                       f"`owmm recover {p} -o OUT.mcap` salvages its complete steps")
        f.seek(0)
        reader = SeekingReader(f)
        try:
            header = reader.get_header()
        except Exception as e:  # noqa: BLE001 - any failure here is a corrupt header
            raise CorruptLogError(p, f"unreadable MCAP header ({type(e).__name__})") from None
        if header.profile != contract.PROFILE:
            raise NotRos2ProfileError(p, f"MCAP profile is {header.profile!r}, not 'ros2'")
        try:
            summary = reader.get_summary()
        except Exception as e:  # noqa: BLE001
            raise TruncatedLogError(p, f"damaged MCAP footer or summary ({type(e).__name__}); "
                                       f"`owmm recover {p} -o OUT.mcap` salvages its complete steps") from None
        if summary is None:
            raise CorruptLogError(p, "MCAP has no summary section (not indexed); "
                                     f"`owmm recover {p} -o OUT.mcap` rebuilds it")
        return p, f, reader
    except BaseException:
        f.close()
        raise


def record_of_message(data: bytes | memoryview) -> dict[str, str] | None:
    """The metadata record a record topic's std_msgs/String carries (a JSON object of
    strings, see contract.RECORD_TOPICS), or None when it is not one."""
    try:
        rec = json.loads(rosmsg.deserialize(data, "std_msgs/msg/String").data)
    except (ValueError, MessageDecodeError):
        return None
    if not isinstance(rec, dict):
        return None
    return {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in rec.items()}


class EpisodeReader:
    """Read one episode log. Use as a context manager or call `close()`."""

    def __init__(self, path: str | os.PathLike[str], *, validate_crcs: bool = False) -> None:
        """`validate_crcs` also checks every chunk's CRC as it is read (what `owmm check`
        does); without it, damage that breaks decompression is still caught."""
        self._validate_crcs = validate_crcs
        self.path, self._f, self._mcap = open_mcap_checked(path)
        try:
            summary = self._mcap.get_summary()
            assert summary is not None       # open_mcap_checked refuses a file without one
            self._summary: Summary = summary
            self.metadata = self._read_metadata()
            self._topics = {c.topic: c for c in self._summary.channels.values()}
            # Where each episode-level record came from: "metadata", or "topic" for a log
            # whose metadata a ROS tool dropped (contract 1.1 repeats them as latched topics).
            self.record_sources: dict[str, str] = {}
            for name in contract.RECORD_TOPICS:
                if name in self.metadata:
                    self.record_sources[name] = "metadata"
                elif (rec := self.topic_record(name)) is not None:
                    self.metadata[name] = rec
                    self.record_sources[name] = "topic"
            md = self.metadata.get(contract.EPISODE_METADATA)
            if md is None:
                raise CorruptLogError(self.path, "not an owmm episode log: no 'owmm.episode' metadata record "
                                                 f"and no {contract.EPISODE_TOPIC} topic")
            where = ("metadata" if self.record_sources[contract.EPISODE_METADATA] == "metadata"
                     else f"record on {contract.EPISODE_TOPIC}")
            try:
                self.episode = EpisodeInfo.from_metadata(md)
            except (KeyError, ValueError) as e:
                raise CorruptLogError(self.path, f"malformed 'owmm.episode' {where} ({e})") from None
            self._ranges: list[tuple[int, int]] | None = None
            self.static_tf = TfBuffer()
            self._scene_frames: list[SceneFrame] | None = None
        except BaseException:
            self._f.close()
            raise

    # --- lifecycle ----------------------------------------------------------
    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> EpisodeReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _corrupt(self, what: str, e: BaseException) -> CorruptLogError:
        return CorruptLogError(self.path, f"{what}: {type(e).__name__}: {e}"[:300])

    # --- metadata -----------------------------------------------------------
    def _read_metadata(self) -> dict[str, dict[str, str]]:
        try:
            return {m.name: dict(m.metadata) for m in self._mcap.iter_metadata()}
        except (McapError, ValueError, EOFError) as e:
            raise self._corrupt("unreadable metadata", e) from None

    def topic_record(self, name: str) -> dict[str, str] | None:
        """The record `name` ("owmm.episode", "owmm.result") as its latched topic carries
        it (the last message), or None when the log has no such topic."""
        topic = contract.RECORD_TOPICS[name]
        if topic not in self._topics:
            return None
        last = None
        for _ch, m in self._iter([topic]):
            last = m
        if last is None:
            return None
        rec = record_of_message(last.data)
        if rec is None:
            raise CorruptLogError(self.path, f"{topic} at {last.log_time} ns is not a JSON record")
        return rec

    @property
    def result(self) -> dict[str, Any] | None:
        """The `owmm.result` record (metrics and extra decoded), or None if the episode
        did not finish (a recovered file, a crash)."""
        md = self.metadata.get(contract.RESULT_METADATA)
        if md is None:
            return None
        out: dict[str, Any] = dict(md)
        for key in ("metrics", "extra"):
            if key in out:
                try:
                    out[key] = json.loads(out[key])
                except ValueError:
                    pass
        if "steps" in out and str(out["steps"]).isdigit():
            out["steps"] = int(out["steps"])
        return out

    @property
    def result_record(self) -> ResultRecord | None:
        """`result` typed, its shape checked (`MalformedRecordError` names the field)."""
        result = self.result
        return None if result is None else ResultRecord.from_json(result, str(self.path))

    @property
    def summary(self) -> Any:
        """The MCAP summary (an `mcap.summary.Summary`; typed Any for callers that read its
        schemas without a None check)."""
        return self._summary

    def channels(self) -> list[ChannelInfo]:
        s = self._summary
        counts = s.statistics.channel_message_counts if s.statistics else {}
        out = []
        for cid, ch in sorted(s.channels.items(), key=lambda kv: kv[1].topic):
            schema = s.schemas.get(ch.schema_id)
            out.append(ChannelInfo(ch.topic, schema.name if schema else "", ch.message_encoding,
                                   schema.encoding if schema else "", int(counts.get(cid, 0)),
                                   dict(ch.metadata)))
        return out

    @property
    def time_range_ns(self) -> tuple[int, int]:
        st = self._summary.statistics
        return (int(st.message_start_time), int(st.message_end_time)) if st else (0, 0)

    # --- raw messages -------------------------------------------------------
    def _iter(self, topics: list[str] | None = None, start: int | None = None,
              end_excl: int | None = None) -> Iterator[tuple[Channel, ChunkMessage]]:
        """Messages in file order, one chunk in memory at a time.

        (mcap's own `iter_messages(log_time_order=False)` queues every chunk's messages
        behind the remaining chunk indexes, which holds the whole file in memory.)
        """
        s = self._summary
        want = None if topics is None else {cid for cid, ch in s.channels.items() if ch.topic in topics}
        try:
            for ci in sorted(s.chunk_indexes, key=lambda c: c.chunk_start_offset):
                if start is not None and ci.message_end_time < start:
                    continue
                if end_excl is not None and ci.message_start_time >= end_excl:
                    continue
                if want is not None and ci.message_index_offsets and not want.intersection(ci.message_index_offsets):
                    continue
                self._f.seek(ci.chunk_start_offset + 1 + 8)
                chunk = Chunk.read(ReadDataStream(self._f))
                for rec in chunk_messages(chunk, validate_crc=self._validate_crcs):
                    if want is not None and rec.channel_id not in want:
                        continue
                    if start is not None and rec.log_time < start:
                        continue
                    if end_excl is not None and rec.log_time >= end_excl:
                        continue
                    yield s.channels[rec.channel_id], rec
        except Exception as e:  # noqa: BLE001 - zstd, CRC, struct, EOF: all mean damaged data
            raise self._corrupt("damaged chunk", e) from None

    def iter_raw(self) -> Iterator[RawMessage]:
        """Every message in file order, undecoded."""
        for ch, m in self._iter():
            yield RawMessage(ch.topic, m.log_time, m.data)

    # --- scene frames -------------------------------------------------------
    @property
    def scene_frames(self) -> list[SceneFrame]:
        """The pre-mapped frames, sorted by index (Image-1 … Image-N)."""
        if self._scene_frames is None:
            self._load_preamble()
        assert self._scene_frames is not None
        return self._scene_frames

    def _load_preamble(self) -> None:
        images: list[tuple[int, int, Any]] = []
        poses: list[tuple[int, Any]] = []
        self._episode_msgs: dict[str, list[RawMessage]] = {}
        topics = [t for t in sorted(_EPISODE_TOPICS) if t in self._topics]
        for ch, m in self._iter(topics) if topics else ():
            self._episode_msgs.setdefault(ch.topic, []).append(RawMessage(ch.topic, m.log_time, m.data))
            if ch.topic not in (contract.SCENE_IMAGES, contract.SCENE_POSES, contract.TF_STATIC):
                continue
            try:
                if ch.topic == contract.TF_STATIC:
                    for stamp, parent, child, pose in rosmsg.tf_poses(m.data):
                        self.static_tf.add_pose(stamp, parent, child, pose, static=True)
                    continue
                msg = rosmsg.deserialize(m.data, contract.TOPICS[ch.topic].type)
            except MessageDecodeError as e:
                raise self._corrupt(f"{ch.topic} at {m.log_time} ns does not decode", e) from None
            if ch.topic == contract.SCENE_IMAGES:
                idx = contract.scene_frame_index(msg.header.frame_id)
                images.append((idx if idx is not None else len(images) + 1, m.log_time, msg))
            else:
                poses.append((m.log_time, msg))
        frames = []
        # Poses pair with images by order of writing (each image is written with its pose).
        for i, (idx, stamp, img) in enumerate(images):
            frame_pose = rosmsg.matrix_of_pose(poses[i][1].pose) if i < len(poses) else None
            if frame_pose is None:
                frame_pose = self.static_tf.lookup(contract.MAP_FRAME, contract.scene_frame_id(idx))
            frames.append(SceneFrame(idx, bytes(img.data), str(img.format),
                                     frame_pose,  # type: ignore[arg-type]  # None for a frame with neither a pose nor tf (a foreign log): kept as read; SceneFrame's readers expect a pose
                                     stamp))
        self._scene_frames = sorted(frames, key=lambda f: f.index)

    def episode_messages(self, topic: str) -> list[RawMessage]:
        """The messages of an episode-level (latched) topic — /map, /tf_static, the scene
        frames — which belong to the episode, not to any step."""
        if self._scene_frames is None:
            self._load_preamble()
        return list(self._episode_msgs.get(topic, []))

    # --- steps --------------------------------------------------------------
    def _step_ranges(self) -> list[tuple[int, int]]:
        if self._ranges is None:
            md = self.metadata.get(contract.INDEX_METADATA)
            ranges: list[tuple[int, int]] | None = None
            if md is not None:
                try:
                    ranges = [(int(a), int(b)) for a, b in json.loads(md["steps"])]
                except (KeyError, ValueError, TypeError):
                    ranges = None
            if ranges is None:   # no index record: read the step records (small, one topic)
                ranges = []
                for _ch, m in self._iter([contract.STEP]) if contract.STEP in self._topics else ():
                    try:
                        rec = json.loads(rosmsg.deserialize(m.data, "std_msgs/msg/String").data)
                        ranges.append((int(rec["start_ns"]), int(rec["end_ns"])))
                    except (ValueError, KeyError, TypeError) as e:
                        raise self._corrupt("malformed step record", e) from None
            self._ranges = ranges
        return self._ranges

    def __len__(self) -> int:
        return len(self._step_ranges())

    def _make_step(self, messages: list[RawMessage], record_data: bytes | memoryview) -> Step:
        try:
            record = json.loads(rosmsg.deserialize(record_data, "std_msgs/msg/String").data)
        except ValueError as e:
            raise self._corrupt("malformed step record", e) from None
        return Step(record, messages, self.static_tf, str(self.path))

    def __iter__(self) -> Iterator[Step]:
        if self._scene_frames is None:
            self._load_preamble()
        buf: list[RawMessage] = []
        for ch, m in self._iter():
            topic = ch.topic
            if topic == contract.STEP:
                yield self._make_step(buf, m.data)
                buf = []
            elif topic not in _EPISODE_TOPICS:
                buf.append(RawMessage(topic, m.log_time, m.data))

    def step(self, k: int) -> Step:
        """Step `k` (0-based; negative counts from the end), through the index."""
        ranges = self._step_ranges()
        n = len(ranges)
        if not -n <= k < n:
            raise StepIndexError(f"{self.path}: step {k} out of range (the log has {n} steps)")
        k %= n
        if self._scene_frames is None:
            self._load_preamble()
        start, end = ranges[k]
        buf: list[RawMessage] = []
        for ch, m in self._iter(None, start, end + 1):
            if ch.topic == contract.STEP:
                return self._make_step(buf, m.data)
            if ch.topic not in _EPISODE_TOPICS:
                buf.append(RawMessage(ch.topic, m.log_time, m.data))
        raise CorruptLogError(self.path, f"step {k} has no step record in its time range")

    def __getitem__(self, k: int) -> Step:
        return self.step(k)

"""Episode logs (and their replay layers) on one playback timeline, read message by message.

Logs play one after another: the first keeps its own times, each next one is shifted to
start `GAP_NS` after the previous one ended, so a multi-episode timeline never goes
back. A replay layer (RUN_DIR/replay/<episode>.mcap from `owmm replay`) shares its
source log's shift and is merged into it by time: its `/owmm/replay/*` topics are extra
channels (its own step records and metadata stay out: the log's are the episode's). Message bytes are never touched — a client receives exactly what the log holds.

Reading streams through the MCAP chunk index (`iter_messages(start_time=…)`): a seek
decodes nothing before the seek point, and memory holds a chunk at a time.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

from mcap.reader import SeekingReader

from owmm_logs import contract
from owmm_logs.reader import EpisodeReader, open_mcap_checked
from replayers.serve.errors import ServeError

GAP_NS = 1_000_000_000


@dataclass(frozen=True)
class ChannelSpec:
    """A served channel, as the logs declare it."""
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema: bytes
    metadata: dict[str, str]

    @property
    def latched(self) -> bool:
        """transient_local in rosbag2's offered_qos_profiles (`durability: 1`)."""
        return "durability: 1\n" in self.metadata.get("offered_qos_profiles", "")


class Message(NamedTuple):
    time: int                           # on the served timeline, ns
    topic: str
    data: bytes                         # the log's CDR bytes, untouched


@dataclass
class _File:
    path: Path
    stream: BinaryIO
    reader: SeekingReader
    topics: dict[int, str]              # channel id → topic
    start: int                          # the file's own first / last message times
    end: int


@dataclass
class Episode:
    """One log on the timeline, with its layer (if any) and shift."""
    log: _File
    layer: _File | None
    offset: int
    start: int = 0                      # on the served timeline
    end: int = 0
    _latched: list[Message] | None = field(default=None, repr=False)


def _open(path: Path, prefix: str = "") -> _File:
    p, stream, reader = open_mcap_checked(path)
    summary = reader.get_summary()
    st = summary.statistics if summary is not None else None
    if summary is None or st is None:
        stream.close()
        raise ServeError(f"{p}: no summary statistics (run `owmm recover` on it first)")
    topics = {cid: ch.topic for cid, ch in summary.channels.items() if ch.topic.startswith(prefix)}
    return _File(p, stream, reader, topics, int(st.message_start_time), int(st.message_end_time))


def _layer_for(run: Path, log: Path) -> Path | None:
    from replayers.replay.rundir import RunDir
    with EpisodeReader(log) as r:
        eid = r.episode.episode_id
    rundir = RunDir(run)
    if not rundir.layers.is_dir():
        raise ServeError(f"{run}: not a replay run directory (no replay/ folder of layers)")
    return rundir.find_layer(eid)


def _time(m: Message) -> int:
    return m.time


class Timeline:
    """The logs, in the order given, on one timeline. Close it (or use `with`)."""

    def __init__(self, logs: list[Path], replay: Path | None = None) -> None:
        if not logs:
            raise ServeError("no log to serve")
        self.episodes: list[Episode] = []
        self.channels: dict[str, ChannelSpec] = {}
        self.warnings: list[str] = []
        try:
            for path in logs:
                EpisodeReader(path).close()                # an owmm episode log, or a clear error
                layer_path = _layer_for(replay, path) if replay is not None else None
                if replay is not None and layer_path is None:
                    self.warnings.append(f"{path}: no replay layer in {replay}")
                log = _open(path)
                layer = _open(layer_path, contract.REPLAY_PREFIX) if layer_path is not None else None
                prev = self.episodes[-1].end if self.episodes else None
                offset = 0 if prev is None else prev + GAP_NS - log.start
                ep = Episode(log, layer, offset)
                ep.start = log.start + offset
                ep.end = max(log.end, layer.end if layer else log.end) + offset
                self.episodes.append(ep)
                for f in (log, layer):
                    if f is not None:
                        self._add_channels(f)
        except BaseException:
            self.close()
            raise

    def _add_channels(self, f: _File) -> None:
        summary = f.reader.get_summary()
        assert summary is not None
        for cid, ch in summary.channels.items():
            if cid not in f.topics:
                continue
            schema = summary.schemas.get(ch.schema_id)
            spec = ChannelSpec(ch.topic, ch.message_encoding, schema.name if schema else "",
                               schema.encoding if schema else "", bytes(schema.data) if schema else b"",
                               dict(ch.metadata))
            known = self.channels.get(ch.topic)
            if known is None:
                self.channels[ch.topic] = spec
            elif (known.schema_name, known.message_encoding) != (spec.schema_name, spec.message_encoding):
                raise ServeError(f"{f.path}: topic {ch.topic} is {spec.schema_name}, but an earlier log has it as "
                                 f"{known.schema_name}: they cannot share a channel")

    # --- the timeline ---------------------------------------------------------------
    @property
    def start(self) -> int:
        return self.episodes[0].start

    @property
    def end(self) -> int:
        return self.episodes[-1].end

    def episode_at(self, t: int) -> int:
        """Index of the episode playing at served time `t` (the next one in a gap)."""
        for i, ep in enumerate(self.episodes):
            if t <= ep.end:
                return i
        return len(self.episodes) - 1

    def _file_messages(self, f: _File, offset: int, start: int) -> Iterator[Message]:
        topics = f.topics
        for _schema, channel, m in f.reader.iter_messages(topics=sorted(set(topics.values())),
                                                          start_time=max(0, start - offset), log_time_order=True):
            yield Message(m.log_time + offset, topics[channel.id], m.data)

    def messages(self, start: int | None = None) -> Iterator[Message]:
        """Every message from served time `start` (default: the beginning) to the end."""
        t0 = self.start if start is None else start
        for ep in self.episodes[self.episode_at(t0):]:
            parts = [self._file_messages(ep.log, ep.offset, t0)]
            if ep.layer is not None:
                parts.append(self._file_messages(ep.layer, ep.offset, t0))
            yield from heapq.merge(*parts, key=_time) if len(parts) > 1 else parts[0]

    def latched_before(self, t: int, topics: set[str] | None = None) -> list[Message]:
        """The latched messages of the episode playing at `t` logged before `t` (what a
        client that joins or seeks there has missed), optionally of `topics` only."""
        ep = self.episodes[self.episode_at(t)]
        if ep._latched is None:
            ep._latched = []
            for f in (ep.log, ep.layer):
                if f is None:
                    continue
                latched = [cid for cid, topic in f.topics.items() if self.channels[topic].latched]
                summary = f.reader.get_summary()
                assert summary is not None
                ids = {summary.channels[c].topic for c in latched}
                if ids:
                    ep._latched.extend(Message(m.log_time + ep.offset, f.topics[ch.id], m.data)
                                       for _s, ch, m in f.reader.iter_messages(topics=sorted(ids)))
            ep._latched.sort(key=_time)
        return [m for m in ep._latched if m.time < t and (topics is None or m.topic in topics)]

    def close(self) -> None:
        for ep in self.episodes:
            for f in (ep.log, ep.layer):
                if f is not None:
                    f.stream.close()

    def __enter__(self) -> Timeline:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

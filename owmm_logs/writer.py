"""EpisodeWriter: one ROS 2 profile MCAP file per episode, crash-safe step by step.

Layout of a file, in order: header (profile ros2) · `owmm.episode` metadata · the
preamble chunk (/owmm/episode, scene frames, their poses, /tf_static, /robot_description)
· one or more chunks per step (with its decision overlay, `owmm_logs.decisions`), the
step's record last · a chunk with /owmm/result · `owmm.result` and `owmm.index` metadata
· summary. The two latched record topics repeat the metadata records as messages
(contract 1.1); the writer alone writes them.

Crash safety: a step's messages are buffered in memory and written, record last, when
the step ends; then the chunk is closed and flushed to the OS. A process killed at any
moment therefore leaves every finished step complete on disk and nothing of the step
in progress; `owmm recover` turns such a file into a valid one.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from owmm_logs import __version__, cdr, contract, decisions, rosmsg
from owmm_logs.data import FETCH_URDF
from owmm_logs.digest import dumps
from owmm_logs.episode import EpisodeInfo
from owmm_logs.errors import WriterError
from owmm_logs.files import named_errors
from owmm_logs.geometry import Intrinsics, Transform
from owmm_logs.records import StepRecord

LIBRARY = f"owmm-logs {__version__}"
# A chunk closes at every step end; this bound only splits unusually large steps.
DEFAULT_CHUNK_SIZE = 8 * 1024 * 1024


_RECORD_TOPICS = frozenset(contract.RECORD_TOPICS.values())


class _Pending:
    """Messages buffered until they are committed as a unit (a step or the preamble)."""

    __slots__ = ("items",)

    def __init__(self) -> None:
        self.items: list[tuple[int, int, str, bytes | memoryview]] = []   # (log_time, seq, topic, data)


class EpisodeWriter:
    """Write one episode log. Use as a context manager::

        with EpisodeWriter("ep.mcap", EpisodeInfo(...)) as w:
            w.add_scene_frame(1, png, "png", T_map_cam, stamp_ns)
            with w.begin_step(start_ns) as s:
                s.camera(stamp_ns, png, "png", depth_m, intrinsics)
                ...
                s.end(end_ns, model="oracle", outcome="ok")
            w.set_result("success", metrics={...})
    """

    def __init__(self, path: str | os.PathLike[str] | IO[bytes], episode: EpisodeInfo, *,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str = "zstd",
                 fsync: bool = False, robot_description: str | bool = True, decisions: bool = True) -> None:
        """`robot_description`: the URDF latched on /robot_description (True: the project's
        fetch.urdf for a Fetch episode that is not a replay layer; False: none).
        `decisions`: draw each step's action as ImageAnnotations + MarkerArray
        (`owmm_logs.decisions`)."""
        self.episode = episode
        self._self_description(robot_description, decisions)
        if isinstance(path, (str, os.PathLike)):
            self.path: Path | None = Path(path)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._stream: IO[bytes] = open(self.path, "wb")
            self._owns_stream = True
        else:
            self.path, self._stream, self._owns_stream = None, path, False
        self._fsync = fsync
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[compression]
        self._mcap = Writer(self._stream, chunk_size=chunk_size, compression=comp)
        self._mcap.start(profile=contract.PROFILE, library=LIBRARY)
        self._mcap.add_metadata(contract.EPISODE_METADATA, episode.to_metadata())
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._types: dict[str, str] = {t.topic: t.type for t in contract.TOPICS.values()}
        self._latched: set[str] = {t.topic for t in contract.TOPICS.values() if t.latched}
        self._last_time: dict[str, int] = {}
        self._seq = 0
        self._preamble: _Pending | None = _Pending()
        self._step: StepWriter | None = None
        self._steps: list[tuple[int, int]] = []
        self._next_index = 0
        self._result: dict[str, str] | None = None
        self._episode_sent = False      # /owmm/episode goes out with the first unit written
        self._closed = False

    # --- context manager ----------------------------------------------------
    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is not None and self._result is None and not isinstance(exc, KeyboardInterrupt):
            self.set_result("error", reason=f"{type(exc).__name__}: {exc}"[:500])
        elif isinstance(exc, KeyboardInterrupt) and self._result is None:
            self.set_result("interrupted", reason="interrupted")
        self.close()

    # --- self-description (/robot_description, the decision overlay) ---------
    def _self_description(self, urdf: str | bool, overlay: bool) -> None:
        self._urdf: str | None = self._robot_description(urdf)
        self._decisions = decisions.DecisionState() if overlay else None

    def _robot_description(self, urdf: str | bool) -> str | None:
        """The URDF to latch: `urdf` itself (none for ""), none for False, and for True the
        bundled Fetch model when the episode is a Fetch's own (not a replay)."""
        if isinstance(urdf, str):
            return urdf or None
        if urdf and self.episode.robot == "fetch" and self.episode.source != "replay":
            return FETCH_URDF.read_text()
        return None

    def add_robot_description(self, urdf: str) -> None:
        """Latch `urdf` on /robot_description instead of the default (a bag's own model)."""
        self._urdf = urdf

    def _end_preamble(self, first_ns: int) -> None:
        """Commit the preamble, the robot description with it (stamped at its first message)."""
        pre = self._preamble
        assert pre is not None
        if self._urdf is not None:
            stamp = min((it[0] for it in pre.items), default=first_ns)
            self._put(pre, contract.ROBOT_DESCRIPTION, stamp, self._urdf)
            self._urdf = None
        if pre.items:
            self._commit(pre)
        self._preamble = None

    def _decide(self, step: StepWriter, ground_truth: dict[str, Any] | None) -> None:
        if self._decisions is not None:
            for topic, stamp, msg in decisions.step_messages(step._inputs, ground_truth, self._decisions,
                                                             self.episode.extra):
                self._put(step._pending, topic, stamp, msg)

    # --- channels -----------------------------------------------------------
    def register_topic(self, topic: str, typename: str, latched: bool = False) -> None:
        """Declare a topic outside the contract table (e.g. replay layers)."""
        known = self._types.get(topic)
        if known is not None and known != typename:
            raise WriterError(f"topic {topic} is {known}, not {typename}")
        self._types[topic] = typename
        if latched:
            self._latched.add(topic)

    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        typename = self._types.get(topic)
        if typename is None:
            raise WriterError(f"topic {topic} is not in the contract; register_topic() it first")
        sid = self._schemas.get(typename)
        if sid is None:
            sid = self._mcap.register_schema(
                name=typename, encoding=contract.SCHEMA_ENCODING,
                data=rosmsg.message_definition(typename).encode())
            self._schemas[typename] = sid
        cid = self._mcap.register_channel(
            topic=topic, message_encoding=contract.MESSAGE_ENCODING, schema_id=sid,
            metadata={"offered_qos_profiles": contract.offered_qos_profiles(topic in self._latched)})
        self._channels[topic] = cid
        return cid

    # --- buffering ----------------------------------------------------------
    def _pending(self) -> _Pending:
        if self._closed:
            raise WriterError("the writer is closed")
        if self._step is not None:
            return self._step._pending
        if self._preamble is None:
            raise WriterError("between steps only static data may be written; begin a step first")
        return self._preamble

    def _put(self, pending: _Pending, topic: str, stamp_ns: int, msg: Any) -> None:
        if topic in _RECORD_TOPICS:       # once each, from the records: a second copy could disagree
            raise WriterError(f"{topic} is written by the writer itself, from its episode and set_result() records")
        typename = self._types.get(topic)
        if typename is None:
            raise WriterError(f"topic {topic} is not in the contract; register_topic() it first")
        if isinstance(msg, str):          # std_msgs/String payloads pass as plain text
            if typename != "std_msgs/msg/String":
                raise WriterError(f"{topic} is {typename}, not std_msgs/msg/String")
            data: bytes | memoryview = cdr.encode_string(msg)
        elif isinstance(msg, bytes):      # already CDR (the high-rate types, see cdr)
            data = msg
        else:
            data = rosmsg.typestore().serialize_cdr(msg, typename)
        if stamp_ns < 0:
            raise WriterError(f"{topic}: negative stamp {stamp_ns}")
        self._seq += 1
        pending.items.append((stamp_ns, self._seq, topic, data))

    def _put_raw(self, pending: _Pending, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        if stamp_ns < 0:
            raise WriterError(f"{topic}: negative stamp {stamp_ns}")
        self._seq += 1
        pending.items.append((int(stamp_ns), self._seq, topic, data))

    def _commit(self, pending: _Pending) -> None:
        with named_errors(self.path):     # a full disk names the file
            self._write_unit(pending)

    def _write_unit(self, pending: _Pending) -> None:
        # Stable time order inside a unit (seq breaks ties, so data is never compared);
        # the step record, written last at end_ns, stays last.
        items = pending.items
        if not self._episode_sent:      # seq 0: first among the unit's earliest messages
            self._episode_sent = True
            items.append((min((it[0] for it in items), default=0), 0, contract.EPISODE_TOPIC,
                          cdr.encode_string(dumps(self.episode.to_metadata()))))
        items.sort()
        last_time = self._last_time
        add = self._mcap.add_message
        channels = self._channels
        for log_time, _seq, topic, data in items:
            last = last_time.get(topic)
            if last is not None and log_time < last:
                raise WriterError(f"{topic}: time goes back ({log_time} < {last} ns)")
            last_time[topic] = log_time
            cid = channels.get(topic)
            add(self._channel(topic) if cid is None else cid, log_time=log_time,
                data=data,  # type: ignore[arg-type]  # mcap types it bytes; it takes len() and writes it, as of a memoryview
                publish_time=log_time)
        items.clear()
        self._mcap.flush()  # type: ignore[no-untyped-call, unused-ignore]  # mcap's Writer.flush has no annotations (only --strict flags it)
        if self._fsync:
            os.fsync(self._stream.fileno())

    # --- episode-level data -------------------------------------------------
    def add_scene_frame(self, index: int, data: bytes, fmt: str, pose: np.ndarray,
                        stamp_ns: int) -> None:
        """A pre-mapped frame: its encoded bytes and T_map_camera (optical frame)."""
        if index < 1:
            raise WriterError(f"scene frame index must be 1-based, got {index}")
        p = self._pending()
        frame = contract.scene_frame_id(index)
        if self._decisions is not None:
            self._decisions.scene_poses[index] = np.asarray(pose, dtype=float)
        self._put(p, contract.SCENE_IMAGES, stamp_ns, rosmsg.compressed_image(stamp_ns, frame, fmt, data))
        self._put(p, contract.SCENE_POSES, stamp_ns, rosmsg.pose_stamped(stamp_ns, contract.MAP_FRAME, pose))
        self._put(p, contract.TF_STATIC, stamp_ns, rosmsg.tf_message(
            stamp_ns, [Transform(contract.MAP_FRAME, frame, pose)]))

    def add_map(self, stamp_ns: int, resolution: float, origin: np.ndarray, data: np.ndarray,
                frame_id: str = contract.MAP_FRAME) -> None:
        """The scene's 2-D occupancy grid (see `rosmsg.occupancy_grid`)."""
        self._put(self._pending(), contract.MAP, stamp_ns,
                  rosmsg.occupancy_grid(stamp_ns, frame_id, resolution, origin, data))

    def add_static_transforms(self, stamp_ns: int, transforms: Iterable[Transform]) -> None:
        self._put(self._pending(), contract.TF_STATIC, stamp_ns, rosmsg.tf_message(stamp_ns, transforms))

    # --- steps --------------------------------------------------------------
    def begin_step(self, start_ns: int, index: int | None = None) -> StepWriter:
        """Open the next step. `index` (default: the count of steps so far) may skip ahead,
        for layers that mirror some steps of another log (a replay of a key-step dataset)."""
        if self._step is not None:
            raise WriterError(f"step {self._step.index} is still open")
        if self._steps and start_ns <= self._steps[-1][1]:
            raise WriterError(f"step {len(self._steps)} starts at {start_ns} ns, "
                              f"not after the previous step's end {self._steps[-1][1]} ns")
        k = self._next_index if index is None else int(index)
        if k < self._next_index:
            raise WriterError(f"step index {k} is not after the previous step's {self._next_index - 1}")
        if self._preamble is not None:
            self._end_preamble(int(start_ns))
        self._step = StepWriter(self, k, int(start_ns))
        return self._step

    def _end_step(self, step: StepWriter, record: dict[str, Any]) -> None:
        self._put(step._pending, contract.STEP, step.end_ns, dumps(record))
        self._commit(step._pending)
        self._steps.append((step.start_ns, step.end_ns))
        self._next_index = step.index + 1
        self._step = None

    def _abort_step(self, step: StepWriter) -> None:
        step._pending.items.clear()
        self._step = None

    def copy_messages(self, messages: Iterable[tuple[str, int, bytes]],
                      step_range: tuple[int, int] | None = None) -> None:
        """Commit already-serialised messages as one unit: the preamble (`step_range`
        None) or a whole step whose record is among them (used by `owmm recover`)."""
        if self._step is not None:
            raise WriterError(f"step {self._step.index} is still open")
        unit = _Pending()
        for topic, log_time, data in messages:
            if topic in _RECORD_TOPICS:    # the writer writes these itself, from its own records
                continue
            if topic not in self._types:
                raise WriterError(f"topic {topic} is not registered")
            if topic == contract.ROBOT_DESCRIPTION:
                self._urdf = None          # the copied log brings its own
            self._put_raw(unit, topic, log_time, data)
        if step_range is not None and self._preamble is not None:
            self._end_preamble(int(step_range[0]))
        self._commit(unit)
        if step_range is not None:
            self._steps.append((int(step_range[0]), int(step_range[1])))
            self._next_index += 1

    @property
    def steps_written(self) -> int:
        return len(self._steps)

    # --- the end ------------------------------------------------------------
    def set_result(self, outcome: str, *, reason: str = "", metrics: dict[str, Any] | None = None,
                   **extra: Any) -> None:
        """The episode's result: why it ended and its episodic metrics."""
        self._result = {"schema": contract.RESULT_SCHEMA, "outcome": outcome, "reason": reason,
                        "metrics": dumps(metrics or {}), "extra": dumps(extra)}

    def close(self) -> None:
        with named_errors(self.path):
            self._close()

    def _close(self) -> None:
        if self._closed:
            return
        if self._step is not None:       # an unfinished step is not part of the episode
            self._abort_step(self._step)
        if self._preamble is not None and (self._preamble.items or self._steps):
            self._end_preamble(0)
        if not self._episode_sent:
            self._commit(_Pending())
        if self._result is not None:
            result = {**self._result, "steps": str(len(self._steps))}
            # Its own small chunk after the last step, at the last time written.
            last = _Pending()
            self._put_raw(last, contract.RESULT_TOPIC, max(self._last_time.values(), default=0),
                          cdr.encode_string(dumps(result)))
            self._commit(last)
            self._mcap.add_metadata(contract.RESULT_METADATA, result)
        self._mcap.add_metadata(contract.INDEX_METADATA, {
            "schema": contract.INDEX_SCHEMA, "steps": dumps([list(s) for s in self._steps])})
        self._mcap.finish()  # type: ignore[no-untyped-call, unused-ignore]  # mcap's Writer.finish has no annotations (only --strict flags it)
        self._stream.flush()
        if self._fsync and hasattr(self._stream, "fileno"):
            os.fsync(self._stream.fileno())
        if self._owns_stream:
            self._stream.close()
        self._closed = True


class StepWriter:
    """The messages of one step, committed together by `end()`."""

    def __init__(self, writer: EpisodeWriter, index: int, start_ns: int) -> None:
        self._w = writer
        self._begin(index, start_ns)

    def _begin(self, index: int, start_ns: int) -> None:
        """The state of a step just begun (a `NullStepWriter`'s too)."""
        self.index = index
        self.start_ns = start_ns
        self.end_ns = start_ns
        self._pending = _Pending()
        self._done = False
        self._inputs: dict[str, tuple[int, Any]] = {}    # the decision overlay's inputs

    def __enter__(self) -> StepWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._done:
            return
        if exc is not None:
            self.abort()
        else:
            self.end(self.end_ns)

    def _put(self, topic: str, stamp_ns: int, msg: Any) -> None:
        if self._done:
            raise WriterError(f"step {self.index} has ended")
        if stamp_ns < self.start_ns:
            raise WriterError(f"step {self.index}: {topic} at {stamp_ns} ns is before the "
                              f"step's start {self.start_ns} ns")
        self.end_ns = max(self.end_ns, int(stamp_ns))
        if topic in decisions.INPUT_TOPICS:
            self._inputs[topic] = (int(stamp_ns), msg)
        self._w._put(self._pending, topic, int(stamp_ns), msg)

    def write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Any message of a registered topic (for converters and replay layers)."""
        self._put(topic, stamp_ns, msg)

    # --- sensors --------------------------------------------------------------
    def camera(self, stamp_ns: int, rgb: bytes, fmt: str, depth: np.ndarray | None,
               intrinsics: Intrinsics, frame_id: str = contract.CAMERA_FRAME) -> None:
        """The ego view: encoded RGB bytes (what the model sees), depth (float m or uint16 mm)."""
        self._put(contract.RGB, stamp_ns, rosmsg.compressed_image(stamp_ns, frame_id, fmt, rgb))
        if depth is not None:
            self._put(contract.DEPTH, stamp_ns, rosmsg.depth_image(stamp_ns, frame_id, depth))
        self._put(contract.CAMERA_INFO, stamp_ns, rosmsg.camera_info(stamp_ns, frame_id, intrinsics))

    def tf(self, stamp_ns: int, transforms: Sequence[Transform]) -> None:
        self._put(contract.TF, stamp_ns, cdr.encode_tf_message(stamp_ns, transforms))

    def joint_state(self, stamp_ns: int, names: Sequence[str], positions: Sequence[float],
                    velocities: Sequence[float] | None = None) -> None:
        self._put(contract.JOINT_STATES, stamp_ns, cdr.encode_joint_state(stamp_ns, names, positions, velocities))

    # --- the agent ------------------------------------------------------------
    def request(self, stamp_ns: int, record: dict[str, Any]) -> None:
        self._put(contract.REQUEST, stamp_ns, dumps(record))

    def response(self, stamp_ns: int, text: str) -> None:
        self._put(contract.RESPONSE, stamp_ns, text)

    def action(self, stamp_ns: int, record: dict[str, Any]) -> None:
        self._put(contract.ACTION, stamp_ns, dumps(record))

    # --- the planners ---------------------------------------------------------
    def path(self, stamp_ns: int, poses: Sequence[np.ndarray], frame_id: str = contract.MAP_FRAME) -> None:
        self._put(contract.PATH, stamp_ns, rosmsg.path_msg(stamp_ns, frame_id, poses))

    def arm_trajectory(self, stamp_ns: int, joint_names: Sequence[str],
                       points: Sequence[tuple[float, Sequence[float]]]) -> None:
        self._put(contract.ARM_TRAJECTORY, stamp_ns,
                  rosmsg.joint_trajectory(stamp_ns, joint_names, points, contract.BASE_FRAME))

    def target(self, stamp_ns: int, point: Sequence[float]) -> None:
        self._put(contract.TARGET, stamp_ns, rosmsg.point_stamped(stamp_ns, contract.MAP_FRAME, point))

    # --- the end --------------------------------------------------------------
    def end(self, end_ns: int | None = None, *, model: str | None = None,
            latency_s: float | None = None, outcome: str = "ok",
            ground_truth: dict[str, Any] | None = None, **extra: Any) -> None:
        """Write the step record (last) and commit the step to disk."""
        if self._done:
            raise WriterError(f"step {self.index} has already ended")
        clash = sorted(set(extra) & set(contract.STEP_RECORD_KEYS))
        if clash:
            raise WriterError(f"step {self.index}: {', '.join(clash)} are fields of the step record itself")
        end = self.end_ns if end_ns is None else int(end_ns)
        if end < self.end_ns:
            raise WriterError(f"step {self.index}: end {end} ns is before its last message {self.end_ns} ns")
        self.end_ns = end
        record = StepRecord(index=self.index, start_ns=self.start_ns, end_ns=end, model=model,
                            latency_s=latency_s, outcome=outcome, ground_truth=ground_truth,
                            extra=extra).to_json()
        self._done = True
        self._w._decide(self, ground_truth)
        self._w._end_step(self, record)

    def abort(self) -> None:
        """Drop the step: nothing of it reaches the file."""
        if not self._done:
            self._done = True
            self._w._abort_step(self)


class NullStepWriter(StepWriter):
    """A step that keeps nothing (see `NullEpisodeWriter`): it reports to its null writer,
    never to an `EpisodeWriter`."""

    def __init__(self, writer: NullEpisodeWriter, index: int, start_ns: int) -> None:
        self._null = writer
        self._begin(index, start_ns)

    def _put(self, topic: str, stamp_ns: int, msg: Any) -> None:
        if stamp_ns < self.start_ns:
            raise WriterError(f"step {self.index}: {topic} at {stamp_ns} ns is before the "
                              f"step's start {self.start_ns} ns")
        self.end_ns = max(self.end_ns, int(stamp_ns))

    def end(self, end_ns: int | None = None, **_: Any) -> None:
        self.end_ns = self.end_ns if end_ns is None else max(self.end_ns, int(end_ns))
        self._done = True
        self._null._null_end(self)

    def abort(self) -> None:
        self._done = True
        self._null._null_end(self, keep=False)


class NullEpisodeWriter:
    """The EpisodeWriter interface with nothing written: a null sink, for measuring what
    recording costs a source (bench/) and for dry runs."""

    def __init__(self, *_: Any, **__: Any) -> None:
        self._steps: list[tuple[int, int]] = []
        self._step: NullStepWriter | None = None

    def __enter__(self) -> NullEpisodeWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def register_topic(self, *_: Any, **__: Any) -> None:
        pass

    def add_scene_frame(self, *_: Any, **__: Any) -> None:
        pass

    def add_static_transforms(self, *_: Any, **__: Any) -> None:
        pass

    def add_map(self, *_: Any, **__: Any) -> None:
        pass

    def add_robot_description(self, *_: Any, **__: Any) -> None:
        pass

    def copy_messages(self, messages: Iterable[tuple[str, int, bytes]],
                      step_range: tuple[int, int] | None = None) -> None:
        if step_range is not None:
            self._steps.append((int(step_range[0]), int(step_range[1])))

    def begin_step(self, start_ns: int, index: int | None = None) -> NullStepWriter:
        if self._steps and start_ns <= self._steps[-1][1]:
            raise WriterError(f"step {len(self._steps)} starts at {start_ns} ns, "
                              f"not after the previous step's end {self._steps[-1][1]} ns")
        self._step = NullStepWriter(self, len(self._steps), int(start_ns))
        return self._step

    def _null_end(self, step: NullStepWriter, keep: bool = True) -> None:
        if keep:
            self._steps.append((step.start_ns, step.end_ns))
        self._step = None

    @property
    def steps_written(self) -> int:
        return len(self._steps)

    def set_result(self, *_: Any, **__: Any) -> None:
        pass

    def close(self) -> None:
        pass

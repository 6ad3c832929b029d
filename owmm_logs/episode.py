"""The episode model: what a log holds, as Python objects.

`EpisodeInfo` ↔ the `owmm.episode` metadata record; `SceneFrame` one pre-mapped posed
frame; `Step` one agent step, decoded lazily from its raw messages so that iterating
a log only pays for what the caller looks at.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from owmm_logs import __version__, contract, rosmsg
from owmm_logs.agent.types import GroundTruth
from owmm_logs.digest import dumps, sha256_hex
from owmm_logs.errors import CorruptLogError, MessageDecodeError
from owmm_logs.geometry import Intrinsics
from owmm_logs.images import decode_image
from owmm_logs.records import RequestRecord, StepRecord
from owmm_logs.tf import TfBuffer


@dataclass(frozen=True)
class EpisodeInfo:
    episode_id: str
    task: str
    scene: str
    split: str = "test"
    seed: int = 0
    robot: str = "fetch"
    source: str = "sim"                   # "sim" | "synthetic" | "rosbag"
    extra: dict[str, Any] = field(default_factory=dict)   # object, receptacles, camera …
    tool_version: str = __version__
    contract_version: str = contract.CONTRACT_VERSION

    def to_metadata(self) -> dict[str, str]:
        return {
            "schema": contract.EPISODE_SCHEMA, "episode_id": self.episode_id, "task": self.task,
            "scene": self.scene, "split": self.split, "seed": str(int(self.seed)),
            "robot": self.robot, "source": self.source, "tool_version": self.tool_version,
            "contract_version": self.contract_version, "extra": dumps(self.extra),
        }

    @classmethod
    def from_metadata(cls, md: dict[str, str]) -> EpisodeInfo:
        """Raises KeyError / ValueError on a malformed record (the reader words the error)."""
        return cls(episode_id=md["episode_id"], task=md["task"], scene=md["scene"],
                   split=md["split"], seed=int(md["seed"]), robot=md["robot"],
                   source=md["source"], extra=json.loads(md.get("extra") or "{}"),
                   tool_version=md["tool_version"], contract_version=md["contract_version"])


@dataclass(frozen=True)
class SceneFrame:
    index: int                 # 1-based, as the prompt numbers it (Image-1 …)
    data: bytes                # the encoded bytes the model sees
    format: str
    pose: np.ndarray           # T_map_camera (optical frame)
    stamp_ns: int

    @cached_property
    def sha256(self) -> str:
        return sha256_hex(self.data)

    @property
    def rgb(self) -> np.ndarray:
        return decode_image(self.data, f"scene frame {self.index}")


@dataclass(frozen=True)
class JointSample:
    stamp_ns: int
    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    efforts: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def of(cls, stamp_ns: int, msg: Any) -> JointSample:
        """From a decoded sensor_msgs/JointState (ROS 1 or ROS 2), stamped `stamp_ns`."""
        def arr(v: Any) -> np.ndarray:
            return np.asarray(v, dtype=np.float64)
        return cls(int(stamp_ns), tuple(map(str, msg.name)), arr(msg.position), arr(msg.velocity),
                   arr(msg.effort))

    def to_msg(self) -> Any:
        """A ROS 2 sensor_msgs/msg/JointState of this sample."""
        return rosmsg.joint_state(self.stamp_ns, self.names, self.positions, self.velocities, self.efforts)

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.names, (float(v) for v in self.positions)))


class RawMessage(NamedTuple):
    """One logged message, undecoded (a tuple: a log holds thousands per step range)."""
    topic: str
    log_time: int
    data: bytes | memoryview      # the CDR bytes (a reader gives a view into its chunk)


class Step:
    """One agent step. Decoding happens on first access of each property."""

    def __init__(self, record: dict[str, Any], messages: list[RawMessage],
                 static_tf: TfBuffer | None = None, source: str = "") -> None:
        self.record = record
        self.messages = messages
        self._static_tf = static_tf
        self.source = source            # the log's path, for error messages

    # --- identity ----------------------------------------------------------
    @cached_property
    def step_record(self) -> StepRecord:
        """The step record, its shape checked once (`MalformedRecordError` names the field)."""
        return StepRecord.from_json(self.record, self.source or "log")

    @property
    def index(self) -> int:
        return self.step_record.index

    @property
    def start_ns(self) -> int:
        return self.step_record.start_ns

    @property
    def end_ns(self) -> int:
        return self.step_record.end_ns

    @property
    def model(self) -> str | None:
        return self.step_record.model

    @property
    def outcome(self) -> str | None:
        return self.step_record.outcome

    @cached_property
    def ground_truth(self) -> GroundTruth | None:
        """Parsed once: the view's camera, world, text and score layers all read it."""
        return GroundTruth.from_json(self.step_record.ground_truth)

    def topic_messages(self, topic: str) -> list[RawMessage]:
        return [m for m in self.messages if m.topic == topic]

    def _first(self, topic: str) -> Any | None:
        for m in self.messages:
            if m.topic == topic:
                return self._decode(m)
        return None

    def _decode(self, m: RawMessage) -> Any:
        try:
            return rosmsg.deserialize(m.data, contract.TOPICS[m.topic].type)
        except Exception as e:  # noqa: BLE001 - a message that does not decode is damaged data
            raise self._damaged(m, e) from None

    def _damaged(self, m: RawMessage, e: BaseException) -> CorruptLogError:
        return CorruptLogError(self.source or "log", f"step {self.record.get('index', '?')}: {m.topic} at "
                               f"{m.log_time} ns does not decode ({type(e).__name__})")

    # --- the camera --------------------------------------------------------
    @cached_property
    def _rgb_msg(self) -> Any | None:
        return self._first(contract.RGB)

    @property
    def rgb_bytes(self) -> bytes | None:
        m = self._rgb_msg
        return None if m is None else bytes(np.asarray(m.data, dtype=np.uint8))

    @property
    def rgb_format(self) -> str | None:
        m = self._rgb_msg
        return None if m is None else str(m.format)

    @property
    def rgb_stamp_ns(self) -> int | None:
        m = self._rgb_msg
        return None if m is None else rosmsg.from_time(m.header.stamp)

    @property
    def camera_frame(self) -> str:
        m = self._rgb_msg
        return m.header.frame_id if m is not None and m.header.frame_id else contract.CAMERA_FRAME

    @cached_property
    def rgb(self) -> np.ndarray | None:
        """The ego view as H×W×3 uint8 RGB."""
        data = self.rgb_bytes
        return None if data is None else decode_image(data, f"step {self.index} RGB")

    @cached_property
    def depth(self) -> np.ndarray | None:
        """Depth in metres (float32, H×W); 0 where invalid."""
        m = self._first(contract.DEPTH)
        return None if m is None else rosmsg.depth_to_metres(m)

    @cached_property
    def intrinsics(self) -> Intrinsics | None:
        m = self._first(contract.CAMERA_INFO)
        return None if m is None else rosmsg.intrinsics_of(m)

    # --- poses -------------------------------------------------------------
    @cached_property
    def tf(self) -> TfBuffer:
        buf = TfBuffer()
        if self._static_tf is not None:
            buf.with_static_of(self._static_tf)
        for m in self.messages:
            if m.topic in (contract.TF, contract.TF_STATIC):
                try:
                    poses = rosmsg.tf_poses(m.data)
                except MessageDecodeError as e:
                    raise self._damaged(m, e) from None
                static = m.topic == contract.TF_STATIC
                for stamp, parent, child, pose in poses:
                    buf.add_pose(stamp, parent, child, pose, static=static)
        return buf

    @cached_property
    def camera_pose(self) -> np.ndarray | None:
        """T_map_camera (optical frame) at the ego image's stamp."""
        return self.tf.lookup(contract.MAP_FRAME, self.camera_frame, self.rgb_stamp_ns)

    @cached_property
    def base_pose(self) -> np.ndarray | None:
        """T_map_base_link at the ego image's stamp."""
        return self.tf.lookup(contract.MAP_FRAME, contract.BASE_FRAME, self.rgb_stamp_ns)

    @cached_property
    def joint_states(self) -> list[JointSample]:
        out = []
        for m in self.topic_messages(contract.JOINT_STATES):
            js = self._decode(m)
            out.append(JointSample.of(rosmsg.from_time(js.header.stamp), js))
        return out

    @property
    def joint_state(self) -> JointSample | None:
        """The joint state when the step began (what the model's view was taken with)."""
        js = self.joint_states
        return js[0] if js else None

    # --- the agent ---------------------------------------------------------
    def _json(self, topic: str) -> dict[str, Any] | None:
        m = self._first(topic)
        return None if m is None else json.loads(m.data)

    @cached_property
    def request(self) -> dict[str, Any] | None:
        return self._json(contract.REQUEST)

    @cached_property
    def request_record(self) -> RequestRecord | None:
        """`request` typed, its shape checked (`MalformedRecordError` names the field)."""
        record = self.request
        return None if record is None else RequestRecord.from_json(record, self.source or "log")

    @cached_property
    def response(self) -> str | None:
        m = self._first(contract.RESPONSE)
        return None if m is None else str(m.data)

    @cached_property
    def action(self) -> dict[str, Any] | None:
        return self._json(contract.ACTION)

    # --- the planners ------------------------------------------------------
    @cached_property
    def path(self) -> list[np.ndarray]:
        m = self._first(contract.PATH)
        return [] if m is None else [rosmsg.matrix_of_pose(p.pose) for p in m.poses]

    @cached_property
    def arm_trajectory(self) -> tuple[list[str], list[tuple[float, np.ndarray]]] | None:
        m = self._first(contract.ARM_TRAJECTORY)
        if m is None:
            return None
        pts = [(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9,
                np.asarray(p.positions, dtype=float)) for p in m.points]
        return list(m.joint_names), pts

    @cached_property
    def target(self) -> tuple[float, float, float] | None:
        m = self._first(contract.TARGET)
        return None if m is None else (float(m.point.x), float(m.point.y), float(m.point.z))

    def __repr__(self) -> str:
        return f"Step(index={self.index}, messages={len(self.messages)}, outcome={self.outcome!r})"

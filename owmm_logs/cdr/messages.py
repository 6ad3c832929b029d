"""The message classes of the types decoded by hand: `typing.NamedTuple`s with the type
store's field names and value types, each carrying its ROS type name as `__msgtype__`.

Each class is a field-less subclass of a NamedTuple of its fields (`_TimeFields` …): a
NamedTuple's body may hold only its fields, and `__msgtype__` is a class attribute, not
a field. The subclass adds no instance storage (`__slots__ = ()`); instances are still
plain tuples of the fields, named after the ROS type.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import numpy as np
import numpy.typing as npt


class _TimeFields(NamedTuple):
    sec: int
    nanosec: int


class Time(_TimeFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "builtin_interfaces/msg/Time"


class _DurationFields(NamedTuple):
    sec: int
    nanosec: int


class Duration(_DurationFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "builtin_interfaces/msg/Duration"


class _HeaderFields(NamedTuple):
    stamp: Time
    frame_id: str


class Header(_HeaderFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "std_msgs/msg/Header"


class _StringFields(NamedTuple):
    data: str


class String(_StringFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "std_msgs/msg/String"


class _Vector3Fields(NamedTuple):
    x: float
    y: float
    z: float


class Vector3(_Vector3Fields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "geometry_msgs/msg/Vector3"


class _PointFields(NamedTuple):
    x: float
    y: float
    z: float


class Point(_PointFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "geometry_msgs/msg/Point"


class _QuaternionFields(NamedTuple):
    x: float
    y: float
    z: float
    w: float


class Quaternion(_QuaternionFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "geometry_msgs/msg/Quaternion"


class _TransformFields(NamedTuple):
    translation: Vector3
    rotation: Quaternion


class Transform(_TransformFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "geometry_msgs/msg/Transform"


class _TransformStampedFields(NamedTuple):
    header: Header
    child_frame_id: str
    transform: Transform


class TransformStamped(_TransformStampedFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "geometry_msgs/msg/TransformStamped"


class _TFMessageFields(NamedTuple):
    transforms: list[TransformStamped]


class TFMessage(_TFMessageFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "tf2_msgs/msg/TFMessage"


class _JointStateFields(NamedTuple):
    header: Header
    name: list[str]
    position: npt.NDArray[np.float64]
    velocity: npt.NDArray[np.float64]
    effort: npt.NDArray[np.float64]


class JointState(_JointStateFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "sensor_msgs/msg/JointState"


class _PoseFields(NamedTuple):
    position: Point
    orientation: Quaternion


class Pose(_PoseFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "geometry_msgs/msg/Pose"


class _PoseStampedFields(NamedTuple):
    header: Header
    pose: Pose


class PoseStamped(_PoseStampedFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "geometry_msgs/msg/PoseStamped"


class _PointStampedFields(NamedTuple):
    header: Header
    point: Point


class PointStamped(_PointStampedFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "geometry_msgs/msg/PointStamped"


class _PathFields(NamedTuple):
    header: Header
    poses: list[PoseStamped]


class Path(_PathFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "nav_msgs/msg/Path"


class _CompressedImageFields(NamedTuple):
    header: Header
    format: str
    data: npt.NDArray[np.uint8]


class CompressedImage(_CompressedImageFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "sensor_msgs/msg/CompressedImage"


class _ImageFields(NamedTuple):
    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: npt.NDArray[np.uint8]


class Image(_ImageFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "sensor_msgs/msg/Image"


class _RegionOfInterestFields(NamedTuple):
    x_offset: int
    y_offset: int
    height: int
    width: int
    do_rectify: bool


class RegionOfInterest(_RegionOfInterestFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "sensor_msgs/msg/RegionOfInterest"


class _CameraInfoFields(NamedTuple):
    header: Header
    height: int
    width: int
    distortion_model: str
    d: npt.NDArray[np.float64]
    k: npt.NDArray[np.float64]
    r: npt.NDArray[np.float64]
    p: npt.NDArray[np.float64]
    binning_x: int
    binning_y: int
    roi: RegionOfInterest


class CameraInfo(_CameraInfoFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "sensor_msgs/msg/CameraInfo"


class _JointTrajectoryPointFields(NamedTuple):
    positions: npt.NDArray[np.float64]
    velocities: npt.NDArray[np.float64]
    accelerations: npt.NDArray[np.float64]
    effort: npt.NDArray[np.float64]
    time_from_start: Duration


class JointTrajectoryPoint(_JointTrajectoryPointFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "trajectory_msgs/msg/JointTrajectoryPoint"


class _JointTrajectoryFields(NamedTuple):
    header: Header
    joint_names: list[str]
    points: list[JointTrajectoryPoint]


class JointTrajectory(_JointTrajectoryFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "trajectory_msgs/msg/JointTrajectory"


class _MapMetaDataFields(NamedTuple):
    map_load_time: Time
    resolution: float
    width: int
    height: int
    origin: Pose


class MapMetaData(_MapMetaDataFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "nav_msgs/msg/MapMetaData"


class _OccupancyGridFields(NamedTuple):
    header: Header
    info: MapMetaData
    data: npt.NDArray[np.int8]


class OccupancyGrid(_OccupancyGridFields):
    __slots__ = ()
    __msgtype__: ClassVar[str] = "nav_msgs/msg/OccupancyGrid"


Message = (
    Time | Duration | Header | String | Vector3 | Point | Quaternion | Transform | TransformStamped | TFMessage
    | JointState | Pose | PoseStamped | PointStamped | Path | CompressedImage | Image | RegionOfInterest
    | CameraInfo | JointTrajectoryPoint | JointTrajectory | MapMetaData | OccupancyGrid)
"""A message of one of the classes here."""

MESSAGE_CLASSES: tuple[type[Message], ...] = (
    Time, Duration, Header, String, Vector3, Point, Quaternion, Transform, TransformStamped, TFMessage,
    JointState, Pose, PoseStamped, PointStamped, Path, CompressedImage, Image, RegionOfInterest, CameraInfo,
    JointTrajectoryPoint, JointTrajectory, MapMetaData, OccupancyGrid)
"""Every message class of this module (each carries its ROS type name as `__msgtype__`)."""

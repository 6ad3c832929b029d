"""The message classes of the types decoded by hand: `typing.NamedTuple`s with the type
store's field names and value types, each carrying its ROS type name as `__msgtype__`."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Time(NamedTuple):
    __msgtype__ = "builtin_interfaces/msg/Time"
    sec: int
    nanosec: int


class Duration(NamedTuple):
    __msgtype__ = "builtin_interfaces/msg/Duration"
    sec: int
    nanosec: int


class Header(NamedTuple):
    __msgtype__ = "std_msgs/msg/Header"
    stamp: Time
    frame_id: str


class String(NamedTuple):
    __msgtype__ = "std_msgs/msg/String"
    data: str


class Vector3(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Vector3"
    x: float
    y: float
    z: float


class Point(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Point"
    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Quaternion"
    x: float
    y: float
    z: float
    w: float


class Transform(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Transform"
    translation: Vector3
    rotation: Quaternion


class TransformStamped(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/TransformStamped"
    header: Header
    child_frame_id: str
    transform: Transform


class TFMessage(NamedTuple):
    __msgtype__ = "tf2_msgs/msg/TFMessage"
    transforms: list[TransformStamped]


class JointState(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/JointState"
    header: Header
    name: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class Pose(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/Pose"
    position: Point
    orientation: Quaternion


class PoseStamped(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/PoseStamped"
    header: Header
    pose: Pose


class PointStamped(NamedTuple):
    __msgtype__ = "geometry_msgs/msg/PointStamped"
    header: Header
    point: Point


class Path(NamedTuple):
    __msgtype__ = "nav_msgs/msg/Path"
    header: Header
    poses: list[PoseStamped]


class CompressedImage(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/CompressedImage"
    header: Header
    format: str
    data: np.ndarray


class Image(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/Image"
    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: np.ndarray


class RegionOfInterest(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/RegionOfInterest"
    x_offset: int
    y_offset: int
    height: int
    width: int
    do_rectify: bool


class CameraInfo(NamedTuple):
    __msgtype__ = "sensor_msgs/msg/CameraInfo"
    header: Header
    height: int
    width: int
    distortion_model: str
    d: np.ndarray
    k: np.ndarray
    r: np.ndarray
    p: np.ndarray
    binning_x: int
    binning_y: int
    roi: RegionOfInterest


class JointTrajectoryPoint(NamedTuple):
    __msgtype__ = "trajectory_msgs/msg/JointTrajectoryPoint"
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray
    time_from_start: Duration


class JointTrajectory(NamedTuple):
    __msgtype__ = "trajectory_msgs/msg/JointTrajectory"
    header: Header
    joint_names: list[str]
    points: list[JointTrajectoryPoint]


class MapMetaData(NamedTuple):
    __msgtype__ = "nav_msgs/msg/MapMetaData"
    map_load_time: Time
    resolution: float
    width: int
    height: int
    origin: Pose


class OccupancyGrid(NamedTuple):
    __msgtype__ = "nav_msgs/msg/OccupancyGrid"
    header: Header
    info: MapMetaData
    data: np.ndarray


MESSAGE_CLASSES: tuple[type, ...] = (
    Time, Duration, Header, String, Vector3, Point, Quaternion, Transform, TransformStamped, TFMessage,
    JointState, Pose, PoseStamped, PointStamped, Path, CompressedImage, Image, RegionOfInterest, CameraInfo,
    JointTrajectoryPoint, JointTrajectory, MapMetaData, OccupancyGrid)
"""Every message class of this module (each carries its ROS type name as `__msgtype__`)."""

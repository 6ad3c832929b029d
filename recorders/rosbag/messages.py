"""Small bag messages, taken out of any ROS version's objects and rebuilt as ROS 2 Humble.

Bag messages are decoded with the bag's own definitions (ROS 1 `CameraInfo` has `D K R P`,
ROS 2 has `d k r p`; ROS 1 headers carry `seq`), so the converter reads their fields by
name and writes the contract's standard ROS 2 types through `owmm_logs.rosmsg`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from owmm_logs import rosmsg
from owmm_logs.geometry import make_transform

_F64 = np.float64


def _field(msg: Any, name: str) -> Any:
    """`msg.name`, or the ROS 1 upper-case spelling (`K` for `k`)."""
    if hasattr(msg, name):
        return getattr(msg, name)
    return getattr(msg, name.upper())


@dataclass(frozen=True)
class CameraModel:
    """The content of a CameraInfo message (hashable, so identical ones are stored once)."""
    frame_id: str
    width: int
    height: int
    distortion_model: str
    d: tuple[float, ...]
    k: tuple[float, ...]
    r: tuple[float, ...]
    p: tuple[float, ...]
    binning_x: int
    binning_y: int
    roi: tuple[int, int, int, int, bool]

    @classmethod
    def of(cls, msg: Any) -> CameraModel:
        roi = msg.roi
        return cls(str(msg.header.frame_id).lstrip("/"), int(msg.width), int(msg.height), str(msg.distortion_model),
                   tuple(float(x) for x in _field(msg, "d")), tuple(float(x) for x in _field(msg, "k")),
                   tuple(float(x) for x in _field(msg, "r")), tuple(float(x) for x in _field(msg, "p")),
                   int(msg.binning_x), int(msg.binning_y),
                   (int(roi.x_offset), int(roi.y_offset), int(roi.height), int(roi.width), bool(roi.do_rectify)))

    @property
    def hfov_deg(self) -> float | None:
        fx = self.k[0] if self.k else 0.0
        return None if fx <= 0 else float(np.degrees(2 * np.arctan(self.width / (2 * fx))))

    def to_msg(self, stamp_ns: int) -> Any:
        """A ROS 2 sensor_msgs/msg/CameraInfo of this model at `stamp_ns`."""
        x, y, h, w, rect = self.roi
        return rosmsg.store_class("sensor_msgs/msg/CameraInfo")(
            header=rosmsg.header(stamp_ns, self.frame_id), height=self.height, width=self.width,
            distortion_model=self.distortion_model, d=np.array(self.d, dtype=_F64),
            k=np.array(self.k, dtype=_F64), r=np.array(self.r, dtype=_F64), p=np.array(self.p, dtype=_F64),
            binning_x=self.binning_x, binning_y=self.binning_y,
            roi=rosmsg.store_class("sensor_msgs/msg/RegionOfInterest")(x_offset=x, y_offset=y, height=h, width=w, do_rectify=rect))





def occupancy_grid(msg: Any, stamp_ns: int) -> Any:
    """A ROS 2 nav_msgs/msg/OccupancyGrid of a bag's map message."""
    info = msg.info
    o = info.origin
    origin = make_transform((o.position.x, o.position.y, o.position.z),
                            (o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w))
    data = np.asarray(msg.data, dtype=np.int8).reshape(int(info.height), int(info.width))
    return rosmsg.occupancy_grid(stamp_ns, str(msg.header.frame_id), float(info.resolution), origin, data)


OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"

"""Which bag topic plays which role: a built-in robot profile, overridable by TOML.

A role (`rgb`, `depth`, `camera_info`, …) names a list of candidate topics in order of
preference; the first one the bag has is used. The Fetch profile lists the raw head
camera before its JPEG stream (raw frames become lossless PNG, which is what the
contract gives models), and the registered depth before its `compressedDepth` stream,
then the contract's own depth topic (the unregistered stream).

A `--map` file overrides the profile role by role::

    profile = "fetch"            # optional: the profile to start from

    [topics]                     # a topic, or a list of alternatives (first present wins)
    rgb = ["/camera/color/image_raw", "/camera/color/image_raw/compressed"]
    depth = "/camera/aligned_depth_to_color/image_raw"
    camera_info = "/camera/color/camera_info"

    [frames]
    map = "map"                  # the fixed frame poses are expressed in
    camera = ""                  # the camera's tf frame; empty: the image header's frame_id
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from owmm_logs import contract
from recorders.rosbag.errors import TopicMapError, read_user_text

# Roles whose topic is a contract topic of the log (warned about when missing).
SENSOR_ROLES = ("rgb", "depth", "camera_info", "tf", "joint_states")
ROLES = ("rgb", "depth", "camera_info", "joint_states", "tf", "tf_static", "odom", "map",
         "request", "response", "action", "step", "scene_images", "scene_poses", "robot_description")
AGENT_ROLES = ("request", "response", "action", "step")


@dataclass(frozen=True)
class TopicMap:
    """Role → candidate topics, plus the frames poses are looked up in."""
    name: str
    robot: str
    topics: dict[str, tuple[str, ...]] = field(default_factory=dict)
    map_frame: str = contract.MAP_FRAME
    camera_frame: str = ""          # empty: the RGB header's frame_id
    file: str = ""                  # the --map file this map was read from ("" for a built-in profile)
    file_roles: tuple[str, ...] = ()  # the roles that file sets

    def candidates(self, role: str) -> tuple[str, ...]:
        return self.topics.get(role, ())

    def resolve(self, role: str, available: set[str] | dict[str, Any]) -> str | None:
        """The first candidate topic of `role` that the bag has."""
        return next((t for t in self.candidates(role) if t in available), None)

    def describe(self, role: str) -> str:
        """The candidates of `role`, for messages ("/a or /b")."""
        c = self.candidates(role)
        return " or ".join(c) if c else "(no topic mapped)"


FETCH = TopicMap(
    name="fetch",
    robot="fetch",
    topics={
        "rgb": ("/head_camera/rgb/image_raw", "/head_camera/rgb/image_raw/compressed"),
        "depth": ("/head_camera/depth_registered/image_raw",
                  "/head_camera/depth_registered/image_raw/compressedDepth",
                  contract.DEPTH),     # the unregistered stream, and what owmm logs write
        "camera_info": ("/head_camera/rgb/camera_info",),
        "joint_states": ("/joint_states",),
        "tf": ("/tf",),
        "tf_static": ("/tf_static",),
        "odom": ("/odom",),
        "map": ("/map",),
        "request": (contract.REQUEST,),
        "response": (contract.RESPONSE,),
        "action": (contract.ACTION,),
        "step": (contract.STEP,),
        "scene_images": (contract.SCENE_IMAGES,),
        "scene_poses": (contract.SCENE_POSES,),
        "robot_description": (contract.ROBOT_DESCRIPTION,),
    },
)

PROFILES: dict[str, TopicMap] = {"fetch": FETCH}


def profile(name: str) -> TopicMap:
    try:
        return PROFILES[name]
    except KeyError:
        raise TopicMapError(f"--profile {name!r}: unknown profile (known: {', '.join(sorted(PROFILES))})") from None


def _topics(path: Path, role: str, value: Any) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items or not all(isinstance(t, str) and t for t in items):
        raise TopicMapError(f"{path}: topics.{role} must be a topic name or a list of them")
    return tuple(items)


def load_topic_map(profile_name: str = "fetch", path: str | Path | None = None) -> TopicMap:
    """The profile `profile_name`, overridden by the TOML file `path` when given."""
    if path is None:
        return profile(profile_name)
    p = Path(path)
    text = read_user_text(p, "topic map file", TopicMapError)
    try:
        doc = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as e:     # nested too deeply: RecursionError
        raise TopicMapError(f"{p}: not valid TOML ({e})") from None
    unknown = set(doc) - {"profile", "robot", "topics", "frames"}
    if unknown:
        raise TopicMapError(f"{p}: unknown key(s) {', '.join(sorted(unknown))} "
                            "(expected profile, robot, [topics], [frames])")
    base = profile(str(doc.get("profile", profile_name)))
    topics = dict(base.topics)
    table = doc.get("topics", {})
    if not isinstance(table, dict):
        raise TopicMapError(f"{p}: [topics] must be a table")
    for role, value in table.items():
        if role not in ROLES:
            raise TopicMapError(f"{p}: unknown role topics.{role} (roles: {', '.join(ROLES)})")
        topics[role] = _topics(p, role, value)
    frames = doc.get("frames", {})
    if not isinstance(frames, dict) or set(frames) - {"map", "camera"}:
        raise TopicMapError(f"{p}: [frames] takes only 'map' and 'camera'")
    for key in ("map", "camera"):
        if key in frames and not isinstance(frames[key], str):
            raise TopicMapError(f"{p}: frames.{key} must be a string")
    if frames.get("map") == "":
        raise TopicMapError(f"{p}: frames.map must not be empty")
    robot = doc.get("robot", base.robot)
    if not isinstance(robot, str) or not robot:
        raise TopicMapError(f"{p}: robot must be a non-empty string")
    return replace(base, name=f"{base.name}+{p.name}", robot=robot, topics=topics, file=str(p),
                   file_roles=tuple(sorted(table)),
                   map_frame=frames.get("map", base.map_frame),
                   camera_frame=frames.get("camera", base.camera_frame))

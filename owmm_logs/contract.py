"""The episode log contract: topics, ROS 2 types, payload schemas, metadata records.

This module is the one place that defines what an owmm episode log holds
(docs/design.md §3). The writer, reader, checker, converter and viewer all take their
names from here, so a change to the contract is a change to this file.
"""

from __future__ import annotations

from dataclasses import dataclass

CONTRACT_VERSION = "1.1"
# Versions readers and `owmm check` accept. 1.1 adds the latched episode/result topics.
READABLE_VERSIONS = ("1.0", "1.1")
PROFILE = "ros2"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"

# --- frames -----------------------------------------------------------------
MAP_FRAME = "map"
ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
CAMERA_FRAME = "head_camera_rgb_optical_frame"
SCENE_FRAME_PREFIX = "scene_frame_"  # + 1-based index: the optical frame of a scene frame


def scene_frame_id(index: int) -> str:
    """The tf frame / header frame_id of scene frame `index` (1-based)."""
    return f"{SCENE_FRAME_PREFIX}{index}"


def scene_frame_index(frame_id: str) -> int | None:
    """Inverse of :func:`scene_frame_id`; None when `frame_id` is not a scene frame."""
    if not frame_id.startswith(SCENE_FRAME_PREFIX):
        return None
    tail = frame_id[len(SCENE_FRAME_PREFIX):]
    return int(tail) if tail.isdigit() and int(tail) >= 1 else None


# --- topics -----------------------------------------------------------------
RGB = "/head_camera/rgb/image_raw/compressed"
DEPTH = "/head_camera/depth/image_raw"
CAMERA_INFO = "/head_camera/rgb/camera_info"
TF = "/tf"
TF_STATIC = "/tf_static"
JOINT_STATES = "/joint_states"
SCENE_IMAGES = "/owmm/scene_frames/compressed"
SCENE_POSES = "/owmm/scene_frames/pose"
REQUEST = "/owmm/agent/request"
RESPONSE = "/owmm/agent/response"
ACTION = "/owmm/agent/action"
STEP = "/owmm/agent/step"
PATH = "/owmm/planner/path"
ARM_TRAJECTORY = "/owmm/planner/arm_trajectory"
TARGET = "/owmm/target"
MAP = "/map"
# Latched copies of the metadata records (contract 1.1): ROS tools that drop MCAP
# metadata (rosbags-convert, ros2 bag) keep messages, so the log stays an episode.
EPISODE_TOPIC = "/owmm/episode"
RESULT_TOPIC = "/owmm/result"
# Self-description for ROS tools (Foxglove, Rerun's MCAP importer): the robot model and
# the agent's decisions drawn as standard visualisation messages (owmm_logs.decisions).
ROBOT_DESCRIPTION = "/robot_description"
ANNOTATIONS = "/owmm/agent/annotations"
MARKERS = "/owmm/agent/markers"

# Durability in rosbag2's offered_qos_profiles: 1 = transient_local, 2 = volatile.
_TRANSIENT_LOCAL = 1
_VOLATILE = 2


RGB_FORMATS: tuple[str, ...] = ("png", "jpeg")
"""How a log may store its colour frames (`sensor_msgs/CompressedImage.format`): lossless
PNG (the authors' frames), or JPEG at `owmm_logs.images.JPEG_QUALITY` (as a robot's
compressed image topic; textured frames ~8× smaller)."""

@dataclass(frozen=True)
class TopicSpec:
    topic: str
    type: str          # ROS 2 type name, e.g. "sensor_msgs/msg/Image"
    what: str
    per_step: bool     # written inside steps (False: once per episode, before step 0)
    latched: bool = False


TOPICS: dict[str, TopicSpec] = {
    s.topic: s
    for s in [
        TopicSpec(RGB, "sensor_msgs/msg/CompressedImage", "ego RGB frames (the bytes the model saw)", True),
        TopicSpec(DEPTH, "sensor_msgs/msg/Image", "ego depth, 16UC1 mm or 32FC1 m", True),
        TopicSpec(CAMERA_INFO, "sensor_msgs/msg/CameraInfo", "head camera intrinsics", True),
        TopicSpec(TF, "tf2_msgs/msg/TFMessage", "map→odom→base_link→…→camera", True),
        TopicSpec(TF_STATIC, "tf2_msgs/msg/TFMessage", "fixed transforms, scene-frame cameras", False, latched=True),
        TopicSpec(JOINT_STATES, "sensor_msgs/msg/JointState", "Fetch joint states", True),
        TopicSpec(SCENE_IMAGES, "sensor_msgs/msg/CompressedImage", "pre-mapped scene frames", False, latched=True),
        TopicSpec(SCENE_POSES, "geometry_msgs/msg/PoseStamped", "scene-frame camera poses in map", False, latched=True),
        TopicSpec(REQUEST, "std_msgs/msg/String", "what the model was asked (JSON)", True),
        TopicSpec(RESPONSE, "std_msgs/msg/String", "the model's raw answer", True),
        TopicSpec(ACTION, "std_msgs/msg/String", "parsed action and 3D target (JSON)", True),
        TopicSpec(STEP, "std_msgs/msg/String", "step boundary records (JSON)", True),
        TopicSpec(PATH, "nav_msgs/msg/Path", "planned base path", True),
        TopicSpec(ARM_TRAJECTORY, "trajectory_msgs/msg/JointTrajectory", "arm motion for pick/place", True),
        TopicSpec(TARGET, "geometry_msgs/msg/PointStamped", "the step's 3D target in map", True),
        TopicSpec(MAP, "nav_msgs/msg/OccupancyGrid", "2-D occupancy grid of the scene (optional)", False,
                  latched=True),
        TopicSpec(EPISODE_TOPIC, "std_msgs/msg/String", "the owmm.episode record (JSON)", False, latched=True),
        TopicSpec(RESULT_TOPIC, "std_msgs/msg/String", "the owmm.result record (JSON)", False, latched=True),
        TopicSpec(ROBOT_DESCRIPTION, "std_msgs/msg/String", "the robot's URDF", False, latched=True),
        TopicSpec(ANNOTATIONS, "foxglove_msgs/msg/ImageAnnotations",
                  "model and ground-truth boxes on the head camera", True),
        TopicSpec(MARKERS, "visualization_msgs/msg/MarkerArray",
                  "target, object, goal and scene-frame frusta in map", True),
    ]
}

# Topics every agent-driven episode must have. Converted robot logs without
# on-robot agent topics (keyframe steps) need only the sensor subset.
_SENSOR_TOPICS = (RGB, DEPTH, CAMERA_INFO, TF, STEP)
_AGENT_TOPICS = (REQUEST, RESPONSE, ACTION, JOINT_STATES, SCENE_IMAGES, SCENE_POSES)


def required_topics(source: str, has_agent: bool = True) -> tuple[str, ...]:
    """Topics `owmm check` requires for a log from `source` ("sim", "synthetic", "rosbag",
    or "replay" for the replay layer `owmm replay` writes beside its results)."""
    if source == "replay":
        return (STEP,)
    if source == "rosbag" and not has_agent:
        return _SENSOR_TOPICS
    return _SENSOR_TOPICS + _AGENT_TOPICS


def step_required_topics(source: str, has_agent: bool = True) -> tuple[str, ...]:
    """Topics every step of a log from `source` must carry a message of."""
    if source == "replay":
        return ()
    return STEP_REQUIRED + (STEP_AGENT_REQUIRED if has_agent else ())


# Topics a step must carry at least one message of (the model's inputs and outputs).
STEP_REQUIRED = (RGB, DEPTH, CAMERA_INFO)
STEP_AGENT_REQUIRED = (REQUEST, RESPONSE, ACTION)

# --- JSON payload schemas ---------------------------------------------------
REQUEST_SCHEMA = "owmm.request/1"
ACTION_SCHEMA = "owmm.action/1"
STEP_SCHEMA = "owmm.step/1"
EPISODE_SCHEMA = "owmm.episode/1"
RESULT_SCHEMA = "owmm.result/1"
INDEX_SCHEMA = "owmm.index/1"

JSON_TOPICS: dict[str, str] = {REQUEST: REQUEST_SCHEMA, ACTION: ACTION_SCHEMA, STEP: STEP_SCHEMA,
                               EPISODE_TOPIC: EPISODE_SCHEMA, RESULT_TOPIC: RESULT_SCHEMA}

# --- metadata records -------------------------------------------------------
EPISODE_METADATA = "owmm.episode"
RESULT_METADATA = "owmm.result"
INDEX_METADATA = "owmm.index"   # step k → [start_ns, end_ns], for random access

# Each latched record topic carries its metadata record's string map as one JSON object,
# key for key, so that a reader rebuilds the record exactly (EpisodeInfo.from_metadata).
RECORD_TOPICS: dict[str, str] = {EPISODE_METADATA: EPISODE_TOPIC, RESULT_METADATA: RESULT_TOPIC}


def is_readable_version(version: str) -> bool:
    """Whether a log of contract `version` is one this library reads and checks."""
    return version in READABLE_VERSIONS


def has_record_topics(version: str) -> bool:
    """Whether a log of contract `version` must carry the latched record topics."""
    parts = version.split(".")
    try:
        return (int(parts[0]), int(parts[1])) >= (1, 1)
    except (IndexError, ValueError):
        return False

EPISODE_REQUIRED_KEYS = (
    "schema", "episode_id", "task", "scene", "split", "seed", "robot", "source",
    "tool_version", "contract_version",
)

OUTCOME_OK = "ok"
"""A step's outcome when its action was carried out."""
OUTCOME_IN_PROGRESS = "in_progress"
"""A step's outcome when it carried out a stage of a pick or place that later steps finish."""

EXPERT_HISTORY = "expert_phase_sentences"
"""The episode record's ``history`` when each step's history is the expert's phase sentence
(the oracle's recordings, as the authors' samples) rather than the previous step's
summarization: a replay then rebuilds each question with the history its request logged."""

# Keys of the step record (owmm.step/1). `ground_truth` is null when unknown.
STEP_RECORD_KEYS = ("schema", "index", "start_ns", "end_ns", "model", "latency_s", "outcome", "ground_truth")
REQUEST_DIGEST_KEYS = ("input_fingerprint", "request_key")

ACTIONS = ("search_scene_frame", "nav_to_point", "pick", "place")

# Depth encodings the contract allows on DEPTH.
DEPTH_ENCODINGS = ("16UC1", "32FC1")


def offered_qos_profiles(latched: bool) -> str:
    """The rosbag2 `offered_qos_profiles` YAML for a channel (reliable, keep-all)."""
    durability = _TRANSIENT_LOCAL if latched else _VOLATILE
    inf = "    sec: 2147483647\n    nsec: 4294967295\n"
    return (
        "- history: 3\n"
        "  depth: 0\n"
        "  reliability: 1\n"
        f"  durability: {durability}\n"
        "  deadline:\n" + inf +
        "  lifespan:\n" + inf +
        "  liveliness: 1\n"
        "  liveliness_lease_duration:\n" + inf +
        "  avoid_ros_namespace_conventions: false\n"
    )


# --- the replay layer (written by `owmm replay`, overlaid by `owmm view --replay`) ----
# One MCAP per replayed episode, RUN_DIR/replay/<episode_id>.mcap (an id that is not a
# plain file name is cleaned and gets a digest suffix: replayers.replay.rundir.episode_key),
# written through EpisodeWriter with the source episode's `owmm.episode` metadata
# (source "replay", extra.source_log / extra.source_episode / extra.model). Its steps keep
# the source steps' indexes and time ranges, so a viewer aligns them on both timelines;
# each step holds the replay topics below, stamped at the source step's action time, and
# the usual /owmm/agent/step record (model = replayed model, outcome = replay status,
# ground_truth). Steps that errored have only REPLAY_STEP (status "error", error = why).
# The file holds no sensor topics: read the frames from the source log.
REPLAY_PREFIX = "/owmm/replay"
REPLAY_RESPONSE = f"{REPLAY_PREFIX}/response"     # std_msgs/String: the replayed model's raw text
REPLAY_ACTION = f"{REPLAY_PREFIX}/action"         # std_msgs/String: owmm.action/1 (+ "model")
REPLAY_TARGET = f"{REPLAY_PREFIX}/target"         # geometry_msgs/PointStamped in map
REPLAY_STEP = f"{REPLAY_PREFIX}/step"             # std_msgs/String: owmm.replay_step/1
REPLAY_STEP_SCHEMA = "owmm.replay_step/1"         # index, start_ns, end_ns, model, status, error,
#                                                   scores, diff, drift, source_log, source_episode

REPLAY_TOPICS: dict[str, str] = {
    REPLAY_RESPONSE: "std_msgs/msg/String",
    REPLAY_ACTION: "std_msgs/msg/String",
    REPLAY_TARGET: "geometry_msgs/msg/PointStamped",
    REPLAY_STEP: "std_msgs/msg/String",
}

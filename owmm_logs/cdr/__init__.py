"""CDR by hand for the contract's message types: the message classes (`messages`), a reader
with zero-copy views of the image messages (`reader`), a writer (`writer`), and the wire
layout they share (`wire`); every public name is here.

Layout (XCDR1, little endian, as ROS 2 writes): a 4-byte encapsulation header, then each
primitive aligned to its size relative to the byte after that header; strings are a
uint32 length (terminating NUL included), the bytes and the NUL; sequences a uint32 count,
then the elements; fixed arrays just the elements. CDR pads a message's end to 4 bytes.

Why by hand. Reading a log decodes several messages per step (tf, joint states, the
agent's strings, camera info, plans), and the rosbags type store costs a process about a
fifth of a second before its first message (importing the ROS 2 Humble store and
generating each type's (de)serialisers). `bench/bench_cdr.py` measures both: a fresh
process decodes its first message of every contract type ~2.5× sooner by hand; per
message, tf is ~2× faster by hand, poses, points, paths and joint states 1.1–1.5×, images
and strings on a par, camera info and joint trajectories ~0.75× — kept by hand all the
same, since a step decodes them and the first one through the store would cost the
process its import. So the reader decodes the contract's types itself
into the `typing.NamedTuple` classes below — the type store's field names and value types
(``float64[]`` and ``uint8[]`` as numpy arrays, ``string[]`` as lists, nested messages as
nested tuples), so `rosmsg.deserialize` callers cannot tell the difference — and the
writer encodes the two high-rate types (tf, joint states) and strings without building
message objects, where building them costs more than the encoding. `tests/test_cdr.py`
checks both field by field and byte for byte against the type store. Anything else —
another type, big-endian CDR — goes to the type store (`owmm_logs.rosmsg`).
"""

from .messages import (
    MESSAGE_CLASSES,
    CameraInfo,
    CompressedImage,
    Duration,
    Header,
    Image,
    JointState,
    JointTrajectory,
    JointTrajectoryPoint,
    MapMetaData,
    Message,
    OccupancyGrid,
    Path,
    Point,
    PointStamped,
    Pose,
    PoseStamped,
    Quaternion,
    RegionOfInterest,
    String,
    TFMessage,
    Time,
    Transform,
    TransformStamped,
    Vector3,
)
from .reader import (
    DECODE_ERRORS,
    DECODERS,
    CdrReader,
    ImageBytes,
    TfPose,
    compressed_image_view,
    decode,
    image_view,
    tf_poses,
)
from .wire import CDR_LE
from .writer import CdrWriter, encode_joint_state, encode_string, encode_tf_message

__all__ = [
    "CDR_LE", "DECODERS", "DECODE_ERRORS", "MESSAGE_CLASSES", "CameraInfo", "CdrReader", "CdrWriter",
    "CompressedImage", "Duration", "Header", "Image", "ImageBytes", "JointState", "JointTrajectory",
    "JointTrajectoryPoint", "MapMetaData", "Message", "OccupancyGrid", "Path", "Point", "PointStamped", "Pose",
    "PoseStamped", "Quaternion", "RegionOfInterest", "String", "TFMessage", "TfPose", "Time",
    "Transform", "TransformStamped", "Vector3", "compressed_image_view", "decode", "encode_joint_state",
    "encode_string", "encode_tf_message", "image_view", "tf_poses",
]

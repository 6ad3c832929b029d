"""The hand CDR codec (`owmm_logs.cdr`) against the rosbags type store: the decoders give
what the store gives, field by field, and the encoders write the store's bytes."""

from __future__ import annotations

import dataclasses
import math
import struct
from typing import Any, Literal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from owmm_logs import cdr, rosmsg
from owmm_logs.errors import CdrError, MessageDecodeError, OwmmError
from owmm_logs.geometry import Intrinsics, Transform, make_transform

#: Unicode surrogates cannot be encoded: no string holds one.
SURROGATES: tuple[Literal["Cs"]] = ("Cs",)
names = st.text(alphabet=st.characters(blacklist_categories=SURROGATES, blacklist_characters="\x00"), max_size=12)
floats = st.floats(-1e6, 1e6, allow_nan=False)
stamps = st.integers(0, 2**40)
vec3 = st.tuples(floats, floats, floats)
angles = st.tuples(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5))


def _pose(t: tuple[float, float, float], ab: tuple[float, float]) -> np.ndarray:
    a, b = ab
    return make_transform(t, (0.0, math.sin(b / 2), math.sin(a / 2), math.cos(a / 2) * math.cos(b / 2)))


def assert_same(ref: Any, ours: Any, where: str = "msg") -> None:
    """`ours` has every field of the type store's `ref`, with equal values of the same types."""
    if dataclasses.is_dataclass(ref):
        assert type(ours).__name__ == type(ref).__name__.rsplit("__", 1)[-1], where
        for f in dataclasses.fields(ref):
            assert_same(getattr(ref, f.name), getattr(ours, f.name), f"{where}.{f.name}")
    elif isinstance(ref, np.ndarray):
        assert isinstance(ours, np.ndarray) and ours.dtype == ref.dtype, where
        np.testing.assert_array_equal(ours, ref, err_msg=where)
    elif isinstance(ref, list):
        assert isinstance(ours, list) and len(ours) == len(ref), where
        for k, (a, b) in enumerate(zip(ref, ours, strict=True)):
            assert_same(a, b, f"{where}[{k}]")
    else:
        assert type(ours) is type(ref) and ours == ref, (where, ref, ours)


def roundtrip(msg: Any, typename: str) -> None:
    data = bytes(rosmsg.serialize(msg, typename))
    assert_same(rosmsg.typestore().deserialize_cdr(data, typename), cdr.decode(data, typename))
    assert_same(rosmsg.typestore().deserialize_cdr(data, typename), rosmsg.deserialize(data, typename))


@settings(max_examples=60, deadline=None)
@given(stamp=stamps, edges=st.lists(st.tuples(names, names, vec3, angles), max_size=5))
def test_tf_message(stamp: int, edges: list) -> None:
    msg = rosmsg.tf_message(stamp, [Transform(p, c, _pose(t, ab)) for p, c, t, ab in edges])
    roundtrip(msg, "tf2_msgs/msg/TFMessage")
    data = bytes(rosmsg.serialize(msg, "tf2_msgs/msg/TFMessage"))
    ref = rosmsg.typestore().deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
    expected = [(rosmsg.from_time(ts.header.stamp), ts.header.frame_id, ts.child_frame_id,
                 (ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z,
                  ts.transform.rotation.x, ts.transform.rotation.y, ts.transform.rotation.z, ts.transform.rotation.w))
                for ts in ref.transforms]
    assert rosmsg.tf_poses(data) == expected                      # the direct path
    with pytest.raises(MessageDecodeError):
        rosmsg.tf_poses(data + bytes(8))


@settings(max_examples=60, deadline=None)
@given(stamp=stamps, joints=st.lists(st.tuples(names, floats, floats), max_size=12), with_vel=st.booleans())
def test_joint_state(stamp: int, joints: list, with_vel: bool) -> None:
    roundtrip(rosmsg.joint_state(stamp, [j[0] for j in joints], [j[1] for j in joints],
                                 [j[2] for j in joints] if with_vel else None), "sensor_msgs/msg/JointState")


@settings(max_examples=60, deadline=None)
@given(text=st.text(alphabet=st.characters(blacklist_categories=SURROGATES, blacklist_characters="\x00"), max_size=300))
def test_string(text: str) -> None:
    roundtrip(rosmsg.string(text), "std_msgs/msg/String")
    assert rosmsg.deserialize(cdr.encode_string(text), "std_msgs/msg/String").data == text


@settings(max_examples=40, deadline=None)
@given(stamp=stamps, frame=names, p=vec3, poses=st.lists(st.tuples(vec3, angles), max_size=6))
def test_points_poses_and_paths(stamp: int, frame: str, p: tuple, poses: list) -> None:
    roundtrip(rosmsg.point_stamped(stamp, frame, p), "geometry_msgs/msg/PointStamped")
    ms = [_pose(t, ab) for t, ab in poses]
    if ms:
        roundtrip(rosmsg.pose_stamped(stamp, frame, ms[0]), "geometry_msgs/msg/PoseStamped")
    roundtrip(rosmsg.path_msg(stamp, frame, ms), "nav_msgs/msg/Path")


@settings(max_examples=40, deadline=None)
@given(stamp=stamps, frame=names, blob=st.binary(max_size=300), fmt=st.sampled_from(["png", "jpeg", "rgb8; png"]),
       hw=st.tuples(st.integers(1, 9), st.integers(1, 9)), mm=st.booleans())
def test_images(stamp: int, frame: str, blob: bytes, fmt: str, hw: tuple[int, int], mm: bool) -> None:
    roundtrip(rosmsg.compressed_image(stamp, frame, fmt, blob), "sensor_msgs/msg/CompressedImage")
    depth = np.arange(hw[0] * hw[1], dtype=np.uint16 if mm else np.float32).reshape(hw)
    roundtrip(rosmsg.depth_image(stamp, frame, depth), "sensor_msgs/msg/Image")


@settings(max_examples=40, deadline=None)
@given(stamp=stamps, frame=names, w=st.integers(1, 4096), h=st.integers(1, 4096), fov=st.floats(20, 150))
def test_camera_info(stamp: int, frame: str, w: int, h: int, fov: float) -> None:
    roundtrip(rosmsg.camera_info(stamp, frame, Intrinsics.from_fov(w, h, fov)), "sensor_msgs/msg/CameraInfo")


@settings(max_examples=40, deadline=None)
@given(stamp=stamps, joints=st.lists(names, max_size=7),
       points=st.lists(st.tuples(st.floats(0, 100), st.lists(floats, min_size=7, max_size=7)), max_size=5))
def test_joint_trajectory(stamp: int, joints: list, points: list) -> None:
    roundtrip(rosmsg.joint_trajectory(stamp, joints, [(t, q[:len(joints)]) for t, q in points]),
              "trajectory_msgs/msg/JointTrajectory")


@settings(max_examples=30, deadline=None)
@given(stamp=stamps, res=st.floats(0.01, 1.0), rows=st.integers(1, 6), cols=st.integers(1, 6), t=vec3, ab=angles)
def test_occupancy_grid(stamp: int, res: float, rows: int, cols: int, t: tuple, ab: tuple) -> None:
    grid = (np.arange(rows * cols).reshape(rows, cols) % 3 * 50 - 1).astype(np.int8)
    roundtrip(rosmsg.occupancy_grid(stamp, "map", res, _pose(t, ab), grid), "nav_msgs/msg/OccupancyGrid")


@pytest.mark.parametrize("cut", [1, 5, 9, 17])
def test_a_truncated_message_raises(cut: int) -> None:
    data = bytes(rosmsg.serialize(rosmsg.joint_state(5, ["a", "b"], [1.0, 2.0]), "sensor_msgs/msg/JointState"))
    with pytest.raises((ValueError, IndexError, struct.error)):
        cdr.decode(data[:-cut], "sensor_msgs/msg/JointState")


def test_another_types_body_or_left_over_bytes_are_errors_as_in_the_type_store() -> None:
    pose = bytes(rosmsg.serialize(rosmsg.pose_stamped(5, "map", np.eye(4)), "geometry_msgs/msg/PoseStamped"))
    js = bytes(rosmsg.serialize(rosmsg.joint_state(5, ["a"], [1.0]), "sensor_msgs/msg/JointState"))
    for data, typename in ((pose, "geometry_msgs/msg/PointStamped"), (js + bytes(12), "sensor_msgs/msg/JointState")):
        with pytest.raises(CdrError, match="bytes left over|bad string|runs past") as info:
            cdr.decode(data, typename)
        assert 4 <= info.value.offset <= len(data)
        with pytest.raises(MessageDecodeError):
            rosmsg.deserialize(data, typename)
        with pytest.raises(Exception, match="size mismatch|deserialize"):      # the type store agrees
            rosmsg.typestore().deserialize_cdr(data, typename)
    assert cdr.decode(js + bytes(3), "sensor_msgs/msg/JointState") is not None   # end padding


def test_damage_through_the_type_store_is_a_decode_error_too() -> None:
    data = bytes(rosmsg.serialize(rosmsg.header(5, "map"), "std_msgs/msg/Header"))   # no direct decoder
    assert rosmsg.deserialize(data, "std_msgs/msg/Header").frame_id == "map"
    with pytest.raises(MessageDecodeError):
        rosmsg.deserialize(data[:-3], "std_msgs/msg/Header")


def test_other_types_and_big_endian_go_to_the_type_store() -> None:
    data = bytes(rosmsg.serialize(rosmsg.string("hi"), "std_msgs/msg/String"))
    assert cdr.decode(data, "std_msgs/msg/Header") is None
    assert cdr.decode(b"\x00\x00" + data[2:], "std_msgs/msg/String") is None


def test_decode_errors_carry_the_type_and_the_problem() -> None:
    data = bytes(rosmsg.serialize(rosmsg.joint_state(5, ["a"], [1.0]), "sensor_msgs/msg/JointState")) + bytes(12)
    with pytest.raises(MessageDecodeError) as info:
        rosmsg.deserialize(data, "sensor_msgs/msg/JointState")
    err = info.value
    assert isinstance(err, OwmmError) and err.exit_code == 2
    assert err.typename == "sensor_msgs/msg/JointState" and err.problem == "12 bytes left over after a " \
        "sensor_msgs/msg/JointState"
    assert str(err) == f"{err.typename}: {err.problem}"
    import pickle
    again = pickle.loads(pickle.dumps(err))
    assert (type(again), again.typename, again.problem) == (MessageDecodeError, err.typename, err.problem)


def test_the_message_classes_are_the_type_stores_types() -> None:
    for cls in cdr.MESSAGE_CLASSES:
        store = rosmsg.store_class(cls.__msgtype__)
        assert cls.__name__ == cls.__msgtype__.rsplit("/", 1)[-1]
        assert cls._fields == tuple(f.name for f in dataclasses.fields(store) if f.name != "__msgtype__"), \
            cls.__msgtype__
    assert set(cdr.DECODERS) <= {cls.__msgtype__ for cls in cdr.MESSAGE_CLASSES}


# --- the encoders ---------------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(stamp=stamps, edges=st.lists(st.tuples(names, names, vec3, angles), max_size=6))
def test_tf_message_bytes_equal_the_type_store(stamp: int, edges: list) -> None:
    trs = [Transform(p, c, _pose(t, ab)) for p, c, t, ab in edges]
    assert cdr.encode_tf_message(stamp, trs) == bytes(rosmsg.serialize(rosmsg.tf_message(stamp, trs),
                                                                       "tf2_msgs/msg/TFMessage"))


@settings(max_examples=150, deadline=None)
@given(stamp=stamps, joints=st.lists(st.tuples(names, floats, floats), max_size=15),
       with_vel=st.booleans(), with_effort=st.booleans(), frame=names)
def test_joint_state_bytes_equal_the_type_store(stamp: int, joints: list, with_vel: bool, with_effort: bool,
                                                frame: str) -> None:
    n = [j[0] for j in joints]
    q = np.array([j[1] for j in joints])
    v = np.array([j[2] for j in joints]) if with_vel else None
    e = q * 2 if with_effort else None
    ref = rosmsg.joint_state(stamp, n, q, v, e)
    ref.header.frame_id = frame
    assert cdr.encode_joint_state(stamp, n, q, v, e, frame_id=frame) == bytes(
        rosmsg.serialize(ref, "sensor_msgs/msg/JointState"))


@settings(max_examples=60, deadline=None)
@given(text=st.text(alphabet=st.characters(blacklist_categories=SURROGATES, blacklist_characters="\x00"), max_size=300))
def test_string_bytes_equal_the_type_store(text: str) -> None:
    assert cdr.encode_string(text) == bytes(rosmsg.serialize(rosmsg.string(text), "std_msgs/msg/String"))


@given(first=st.lists(names, max_size=6), second=st.lists(names, max_size=6), frame=names)
def test_repeated_joint_names_decode_like_fresh_ones(first: list, second: list, frame: str) -> None:
    """Names reused from the previous message are the ones this message holds, whatever the
    two share (a prefix, the count, the alignment the header's frame id leaves)."""
    for joints in (first, first, second, first):
        data = cdr.encode_joint_state(7, joints, np.zeros(len(joints)), None, None, frame_id=frame)
        msg = cdr.decode(data, "sensor_msgs/msg/JointState")
        assert msg is not None and msg.name == joints
        msg.name.append("changed by the caller")        # the next decode does not see it

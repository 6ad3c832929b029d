"""The converter's pieces on their own: header peeking, image decoding, schedules, topic
maps, the tf store, labels."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from owmm_logs.geometry import Transform, make_transform
from recorders.rosbag import images
from recorders.rosbag.bag import header_of
from recorders.rosbag.errors import (
    LabelsError,
    ScheduleError,
    TopicMapError,
    UnsupportedImageError,
)
from recorders.rosbag.labels import load_labels
from recorders.rosbag.poses import TfStore
from recorders.rosbag.schedule import (
    TimePoint,
    nearest,
    parse_scene_frames,
    parse_steps,
    pick,
    read_times,
)
from recorders.rosbag.topicmap import FETCH, load_topic_map
from tests.bagmaker import compressed_depth

NS = 1_000_000_000
R1, R2 = get_typestore(Stores.ROS1_NOETIC), get_typestore(Stores.ROS2_HUMBLE)


def _image(store, **kw):
    T = store.types
    hdr = dict(stamp=T["builtin_interfaces/msg/Time"](sec=1_700_000_123, nanosec=456), frame_id="cam_optical")
    if store is R1:
        hdr["seq"] = 7
    return T["sensor_msgs/msg/Image"](header=T["std_msgs/msg/Header"](**hdr), **kw)


def _raw(arr: np.ndarray, encoding: str, step: int | None = None, big: bool = False):
    h, w = arr.shape[:2]
    row = arr.nbytes // h
    step = step or row
    buf = np.zeros((h, step), np.uint8)
    buf[:, :row] = np.ascontiguousarray(arr).view(np.uint8).reshape(h, row)
    return _image(R2, height=h, width=w, encoding=encoding, is_bigendian=int(big), step=step, data=buf.reshape(-1))


@pytest.mark.parametrize("store,ros1", [(R1, True), (R2, False)])
def test_header_is_read_from_the_serialised_bytes(store, ros1: bool) -> None:
    msg = _image(store, height=1, width=1, encoding="mono8", is_bigendian=0, step=1, data=np.zeros(1, np.uint8))
    typ = "sensor_msgs/msg/Image"
    raw = store.serialize_ros1(msg, typ) if ros1 else store.serialize_cdr(msg, typ)
    assert header_of(raw, ros1) == (1_700_000_123 * NS + 456, "cam_optical")
    with pytest.raises(ValueError):
        header_of(raw[:10], ros1)


def test_padded_rows_and_big_endian_depth() -> None:
    px = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    data, fmt = images.rgb_frame(_raw(px, "rgb8", step=20), images.IMAGE)
    assert fmt == "png"
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert decoded is not None and np.array_equal(decoded[..., ::-1], px)
    mm = np.array([[1, 2, 3], [1000, 2000, 65535]], np.uint16)
    out = images.depth_frame(_raw(mm.astype(">u2"), "16UC1", step=8, big=True), images.IMAGE)
    assert out.dtype == np.uint16 and np.array_equal(out, mm)
    m = np.array([[0.5, np.nan], [1.25, 3.0]], np.float32)
    out = images.depth_frame(_raw(m, "32FC1"), images.IMAGE)
    assert out.dtype == np.float32 and np.array_equal(out, m, equal_nan=True)


def test_compressed_depth_variants() -> None:
    T = R2.types

    def comp(fmt: str, data: bytes):
        return T["sensor_msgs/msg/CompressedImage"](header=_image(R2, height=0, width=0, encoding="", is_bigendian=0,
                                                                  step=0, data=np.zeros(0, np.uint8)).header,
                                                    format=fmt, data=np.frombuffer(data, np.uint8))
    mm = (np.arange(12, dtype=np.uint16).reshape(3, 4) * 100 + 500)
    png = cv2.imencode(".png", mm)[1].tobytes()
    for fmt, data in [("16UC1; compressedDepth png", compressed_depth(mm, None)),
                      ("16UC1; compressedDepth", png),           # the oldest codec: no config header
                      ("16UC1; png", png)]:
        assert np.array_equal(images.depth_frame(comp(fmt, data), images.COMPRESSED), mm), fmt
    m = mm.astype(np.float32) / 1000
    m[0, 0] = 0.0
    out = images.depth_frame(comp("32FC1; compressedDepth png", compressed_depth(None, m)), images.COMPRESSED)
    assert np.isnan(out[0, 0]) and np.allclose(out[1:], m[1:], atol=1e-3)
    with pytest.raises(UnsupportedImageError, match="RVL"):
        images.check_depth_stream(comp("16UC1; compressedDepth rvl", b"xx"), images.COMPRESSED, "/d")
    with pytest.raises(UnsupportedImageError, match="neither JPEG nor PNG"):
        images.check_rgb_stream(comp("tiff", b"II*\x00...."), images.COMPRESSED, "/c")
    with pytest.raises(ValueError, match="holds no PNG"):
        images.depth_frame(comp("16UC1; compressedDepth", struct.pack("<iff", 0, 0, 0) + b"garbage"),
                           images.COMPRESSED)


def test_truncated_image_data_is_a_value_error() -> None:
    msg = _raw(np.zeros((4, 4, 3), np.uint8), "rgb8")
    msg.data = msg.data[:20]
    with pytest.raises(ValueError, match="does not fit"):
        images.rgb_frame(msg, images.IMAGE)


def test_schedules(tmp_path: Path) -> None:
    assert parse_steps("auto").kind == "auto" and parse_steps(" agent ").kind == "agent"
    ev = parse_steps("every:0.5")
    assert ev.targets(10 * NS, 11 * NS, 0) == [10 * NS, 10 * NS + NS // 2, 11 * NS]
    sp = parse_scene_frames("spread:4")
    assert sp.targets(0, 8 * NS, 0) == [NS, 3 * NS, 5 * NS, 7 * NS]
    t = tmp_path / "t.toml"
    t.write_text("times = [1, 2.5, \"3s\", \"1700000000000000000ns\"]\n")
    got = parse_steps(f"times:{t}").times
    assert got == (TimePoint(NS, False), TimePoint(int(2.5 * NS), False), TimePoint(3 * NS, False),
                   TimePoint(1_700_000_000 * NS, True))
    assert got[0].resolve(100) == NS + 100 and got[3].resolve(100) == 1_700_000_000 * NS
    j = tmp_path / "t.json"
    j.write_text('{"steps": [{"time": 4}, {"time": 1}]}')
    assert [p.value_ns for p in read_times(j)] == [4 * NS, NS]
    for bad in ("every:-1", "every:nan", "spread:x", "times:", "every:1:2"):
        with pytest.raises(ScheduleError):
            (parse_scene_frames if bad.startswith("spread") else parse_steps)(bad)


def test_nearest_and_pick() -> None:
    stamps = [0, 10, 20, 30]
    assert [nearest(stamps, t) for t in (-5, 4, 5, 6, 29, 99)] == [0, 0, 0, 1, 3, 3]
    assert pick(stamps, [1, 2, 19, 31, 200], slack_ns=50) == ([0, 2, 3], 1)
    assert pick([], [1]) == ([], 1)


def test_topic_map_override(tmp_path: Path) -> None:
    p = tmp_path / "m.toml"
    p.write_text('robot = "stretch"\n[topics]\nrgb = "/cam/image"\ndepth = ["/cam/depth", "/cam/depth/c"]\n'
                 '[frames]\ncamera = "cam_optical"\n')
    m = load_topic_map("fetch", p)
    assert m.robot == "stretch" and m.camera_frame == "cam_optical" and m.map_frame == "map"
    assert m.candidates("rgb") == ("/cam/image",) and m.candidates("tf") == FETCH.candidates("tf")
    assert m.resolve("depth", {"/cam/depth/c": 1}) == "/cam/depth/c"
    assert FETCH.candidates("rgb")[0] == "/head_camera/rgb/image_raw"     # raw (lossless) before JPEG
    with pytest.raises(TopicMapError, match="unknown profile"):
        load_topic_map("pr2")


def test_tf_store_interpolates_and_measures_extrapolation() -> None:
    s = TfStore()
    s.add(0, "map", "odom", (0, 0, 0), (0, 0, 0, 1), static=True)
    for t, x in ((2 * NS, 2.0), (0, 0.0), (NS, 1.0)):            # out of order on purpose
        s.add(t, "odom", "base", (x, 0, 0), (0, 0, math.sin(x / 4), math.cos(x / 4)))
    s.add_static(Transform("base", "cam", make_transform((0, 0, 1.0))))
    s.finish()
    assert s.chain("cam") == ["cam", "base", "odom", "map"] and s.root("cam") == "map"
    look = s.lookup("map", "cam", NS // 2)
    assert look.matrix is not None
    assert look.gap_ns == 0 and np.allclose(look.matrix[:3, 3], [0.5, 0, 1.0])
    yaw = math.atan2(look.matrix[1, 0], look.matrix[0, 0])
    assert yaw == pytest.approx(0.25)                       # slerp half-way between 0 and 0.5 rad
    assert s.lookup("map", "cam", 5 * NS).gap_ns == 3 * NS  # clamped, 3 s past the last sample
    assert s.coverage("cam") == (0, 2 * NS) and s.coverage("odom") is None
    edges = s.dynamic_at(NS // 2)
    assert [(e.parent, e.child) for e in edges] == [("odom", "base")]
    assert s.lookup("map", "elsewhere", 0).matrix is None


def test_labels_accept_wrapped_boxes_and_keep_extra_keys(tmp_path: Path) -> None:
    p = tmp_path / "l.toml"
    p.write_text('[[steps]]\naction = "place"\nbox = [[1, 2, 3, 4]]\npoint = [1.0, 2.0, 0.5]\nwho = "ann"\n')
    lab = load_labels(p)
    gt = lab.steps[0]
    assert gt.box == (1.0, 2.0, 3.0, 4.0) and gt.point == (1.0, 2.0, 0.5) and gt.extra == {"who": "ann"}
    lab.check_fits(1, 0)
    with pytest.raises(LabelsError, match="made 0 step"):
        lab.check_fits(0, 0)
    q = tmp_path / "l.labels"                                # no suffix: JSON, else TOML
    q.write_text('[{"action": "search_scene_frame", "frame": 2}]')
    assert load_labels(q).steps[0].frame == 2

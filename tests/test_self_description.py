"""Logs that describe themselves: /robot_description (latched URDF) and the per-step decision
overlay (foxglove_msgs/ImageAnnotations, visualization_msgs/MarkerArray), read back by
third-party readers (mcap + mcap_ros2, rosbags AnyReader) and by Rerun's MCAP importer."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from owmm_logs import contract, decisions
from owmm_logs.data import FETCH_URDF
from owmm_logs.episode import EpisodeInfo
from owmm_logs.geometry import Intrinsics
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter
from tests.conftest import console_tool

NEW_TOPICS = (contract.ROBOT_DESCRIPTION, contract.ANNOTATIONS, contract.MARKERS)


def _mcap_ros2(path: Path) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {}     # mcap_ros2's messages are built at run time: untyped
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=list(NEW_TOPICS)):
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def _steps(path: Path) -> list[dict]:
    with EpisodeReader(path) as r:
        return [{"record": s.record, "action": s.action} for s in r]


def _colour(c: Any) -> tuple[float, float, float, float]:
    return (c.r, c.g, c.b, c.a)


def test_new_topics_read_back_with_mcap_ros2(synthetic_log: Path) -> None:
    got = _mcap_ros2(synthetic_log)
    steps = _steps(synthetic_log)
    assert len(got[contract.ROBOT_DESCRIPTION]) == 1
    assert got[contract.ROBOT_DESCRIPTION][0][1].data == FETCH_URDF.read_text()
    assert len(got[contract.ANNOTATIONS]) == len(got[contract.MARKERS]) == len(steps) == 8

    with open(synthetic_log, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    by_topic = {ch.topic: ch for ch in summary.channels.values()}
    assert "durability: 1" in by_topic[contract.ROBOT_DESCRIPTION].metadata["offered_qos_profiles"]  # latched
    assert "durability: 2" in by_topic[contract.ANNOTATIONS].metadata["offered_qos_profiles"]
    for topic, typename in ((contract.ANNOTATIONS, "foxglove_msgs/msg/ImageAnnotations"),
                            (contract.MARKERS, "visualization_msgs/msg/MarkerArray")):
        schema = summary.schemas[by_topic[topic].schema_id]
        assert schema.name == typename and schema.encoding == "ros2msg"
    assert b"MSG: foxglove_msgs/PointsAnnotation" in summary.schemas[by_topic[contract.ANNOTATIONS].schema_id].data
    # The description comes before every step: a late subscriber gets it latched, a player sees it first.
    assert got[contract.ROBOT_DESCRIPTION][0][0] <= min(s["record"]["start_ns"] for s in steps)

    boxed = 0
    for (t, ann), (tm, arr), step in zip(got[contract.ANNOTATIONS], got[contract.MARKERS], steps):
        rec, action = step["record"], step["action"]
        assert rec["start_ns"] <= t <= rec["end_ns"] and rec["start_ns"] <= tm <= rec["end_ns"]
        labels = [x.text for x in ann.texts]
        truth = rec["ground_truth"]
        if action["box"] is not None:
            boxed += 1
            model, gt = ann.points[0], ann.points[1]
            x1, y1, x2, y2 = (v * 128 / 1000 for v in action["box"])
            assert [c for p in model.points for c in (p.x, p.y)] == pytest.approx([x1, y1, x2, y1, x2, y2, x1, y2])
            assert model.type == 2 and _colour(model.outline_color) == pytest.approx(decisions.MODEL)
            assert _colour(gt.outline_color) == pytest.approx(decisions.TRUTH)
            assert f"model: {action['kind']}" in labels and f"truth: {truth['action']}" in labels
            assert ann.points[0].timestamp.sec * 10**9 + ann.points[0].timestamp.nanosec == t
        else:
            assert not ann.points
            assert f"model: search_scene_frame → Image-{action['frame']}" in labels
        kinds = {(m.ns, m.type) for m in arr.markers}
        assert arr.markers[0].action == 3                  # DELETEALL: each step replaces the last
        assert ("scene_frames", 5) in kinds                # frusta as LINE_LIST
        assert all(m.header.frame_id == "map" for m in arr.markers)
        if action["target"] is not None and action["target"]["valid"]:
            [sphere] = [m for m in arr.markers if m.ns == "target" and m.type == 2]
            p = action["target"]["point"]
            assert (sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z) == pytest.approx(p)
    assert boxed >= 4


def test_the_retrieved_scene_frame_is_highlighted(synthetic_log: Path) -> None:
    got = _mcap_ros2(synthetic_log)
    retrieved = None
    seen_search = False
    for (_t, arr), step in zip(got[contract.MARKERS], _steps(synthetic_log)):
        if step["action"]["kind"] == "search_scene_frame":
            retrieved, seen_search = step["action"]["frame"], True
        frusta = {m.id: m for m in arr.markers if m.ns == "scene_frames"}
        assert sorted(frusta) == list(range(1, len(frusta) + 1)) and len(frusta) >= 8
        for i, m in frusta.items():
            assert len(m.points) == 16
            if i == retrieved:
                assert _colour(m.color) == pytest.approx(decisions.MODEL) and m.scale.x > 0.01
            else:
                assert _colour(m.color) != pytest.approx(decisions.MODEL)
    assert seen_search


def test_new_topics_read_back_with_rosbags_anyreader(synthetic_log: Path) -> None:
    counts: dict[str, int] = {}
    # The Humble store has no foxglove_msgs: the definitions embedded in the log describe them.
    with AnyReader([synthetic_log], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic in NEW_TOPICS]
        assert {c.topic for c in conns} == set(NEW_TOPICS)
        for conn, _t, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)     # rosbags' run-time classes: untyped
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == contract.ROBOT_DESCRIPTION:
                assert msg.data.startswith("<?xml") and "<robot name=\"fetch\">" in msg.data
            elif conn.topic == contract.ANNOTATIONS:
                assert msg.texts and all(t.font_size > 0 for t in msg.texts)
            else:
                assert msg.markers and msg.markers[0].action == 3
    assert counts == {contract.ROBOT_DESCRIPTION: 1, contract.ANNOTATIONS: 8, contract.MARKERS: 8}


def _info(**kw: object) -> EpisodeInfo:
    fields: dict[str, object] = {"episode_id": "e", "task": "t", "scene": "s", "split": "test", "seed": 0,
                                 "source": "sim", **kw}
    return EpisodeInfo(**fields)  # type: ignore[arg-type]  # the cases give EpisodeInfo's own fields


def _topics(path: Path) -> dict[str, int]:
    with EpisodeReader(path) as r:
        return {c.topic: c.count for c in r.channels()}


def test_robot_description_is_the_episode_robots_and_can_be_replaced_or_left_out(tmp_path: Path) -> None:
    k = Intrinsics(64, 48, 40.0, 40.0, 32.0, 24.0)
    own = '<?xml version="1.0"?><robot name="mine"><link name="base_link"/></robot>'
    for name, kwargs, replace, want in (("default", {}, None, FETCH_URDF.read_text()),
                                        ("own", {}, own, own),
                                        ("none", {"robot_description": False}, None, None),
                                        ("other_robot", {"info": _info(robot="stretch")}, None, None)):
        path = tmp_path / f"{name}.mcap"
        info = kwargs.pop("info", _info())
        with EpisodeWriter(path, info, **kwargs) as w:  # type: ignore[arg-type]  # each case's options are the writer's keyword arguments
            if replace is not None:
                w.add_robot_description(replace)
            with w.begin_step(10) as s:
                s.camera(10, b"\x89PNG", "png", None, k)
                s.end(20)
        with EpisodeReader(path) as r:
            msgs = r.episode_messages(contract.ROBOT_DESCRIPTION)
            assert [json.dumps(m.topic) for m in msgs] == ([] if want is None else [json.dumps(contract.ROBOT_DESCRIPTION)])
            if want is not None:
                from owmm_logs import rosmsg
                assert rosmsg.deserialize(msgs[0].data, "std_msgs/msg/String").data == want
                assert msgs[0].log_time == 10
            # Latched, it belongs to the episode: no step carries it.
            assert all(m.topic != contract.ROBOT_DESCRIPTION for st in r for m in st.messages)
        # A step without an action record (a converted keyframe) draws nothing.
        assert contract.ANNOTATIONS not in _topics(path) and contract.MARKERS not in _topics(path)


def test_overlay_can_be_turned_off_and_replay_layers_carry_no_robot(tmp_path: Path, synthetic_log: Path) -> None:
    with EpisodeReader(synthetic_log) as r:
        steps = list(r)[:2]
    for name, info, kwargs in (("off", _info(), {"decisions": False}), ("layer", _info(source="replay"), {})):
        path = tmp_path / f"{name}.mcap"
        with EpisodeWriter(path, info, **kwargs) as w:  # type: ignore[arg-type]  # each case's options are the writer's keyword arguments
            for st in steps:
                assert st.action is not None
                with w.begin_step(st.record["start_ns"]) as s:
                    s.action(st.record["start_ns"], st.action)
                    s.end(st.record["end_ns"])
        topics = _topics(path)
        assert contract.ANNOTATIONS not in topics        # no camera in either: nothing to annotate
        if name == "off":
            assert contract.MARKERS not in topics and topics[contract.ROBOT_DESCRIPTION] == 1
        else:
            assert topics[contract.MARKERS] == 2 and contract.ROBOT_DESCRIPTION not in topics


def _store(data: bytes, typename: str) -> Any:
    """`data` decoded by the rosbags type store — and, re-serialised by it, the same bytes.
    (Its message classes are generated at run time: untyped, hence Any.)"""
    from owmm_logs import rosmsg
    store = rosmsg.typestore()
    msg = store.deserialize_cdr(data, typename)
    assert bytes(store.serialize_cdr(msg, typename)) == data
    return msg


def test_image_annotations_of_an_invalid_answer_say_why() -> None:
    k = Intrinsics(100, 50, 50.0, 50.0, 50.0, 25.0)
    ann = _store(decisions.image_annotations(5, k, {"valid": False, "error": "no JSON object"},
                                             {"action": "pick", "box": [0, 0, 500, 1000], "frame": None}),
                 decisions.ANNOTATIONS_TYPE)
    assert [t.text for t in ann.texts] == ["model: invalid (no JSON object)", "truth: pick"]
    [gt] = ann.points
    assert [(p.x, p.y) for p in gt.points] == [(0, 0), (50, 0), (50, 50), (0, 50)]
    assert ann.texts[0].timestamp.nanosec == 5 and ann.texts[0].position.y == 8.0


def test_frustum_corners_lie_on_the_camera_rays() -> None:
    k = Intrinsics(64, 48, 32.0, 32.0, 32.0, 24.0)
    pose = np.eye(4)
    pose[:3, 3] = (1.0, 2.0, 3.0)
    arr = _store(decisions.marker_array(1, k, None, None, decisions.DecisionState({1: pose}, None), {}),
                 decisions.MARKERS_TYPE)
    [fr] = [m for m in arr.markers if m.ns == "scene_frames"]
    pts = np.array([(p.x, p.y, p.z) for p in fr.points])
    d = decisions.FRUSTUM_DEPTH_M
    assert pts[0] == pytest.approx([1.0, 2.0, 3.0])
    assert pts[1] == pytest.approx([1.0 - 32 / 32 * d, 2.0 - 24 / 32 * d, 3.0 + d])
    assert pts[5] == pytest.approx([1.0 + 32 / 32 * d, 2.0 - 24 / 32 * d, 3.0 + d])


def test_every_overlay_message_is_the_type_stores_bytes(synthetic_log: Path) -> None:
    """Encoded by hand (`owmm_logs.decisions`): each message of a log, decoded and
    re-serialised by the rosbags type store, gives back its bytes exactly."""
    n = 0
    with EpisodeReader(synthetic_log) as r:
        for st in r:
            for topic, typename in ((contract.ANNOTATIONS, decisions.ANNOTATIONS_TYPE),
                                    (contract.MARKERS, decisions.MARKERS_TYPE)):
                for m in st.topic_messages(topic):
                    _store(bytes(m.data), typename)
                    n += 1
    assert n == 16
    # Odd inputs too: unicode labels, several boxes and circles, markers with text and points.
    k = Intrinsics(33, 17, 20.0, 20.0, 16.5, 8.5)
    _store(decisions.image_annotations(3_000_000_001, k, {"valid": True, "kind": "pläce", "box": [1, 2, 999, 998],
                                                          "target": {"pixel": [3.5, 4.5]}},
                                       {"action": "search_scene_frame", "frame": 3}), decisions.ANNOTATIONS_TYPE)
    state = decisions.DecisionState({i: np.eye(4) for i in (1, 2, 3)}, 2)
    _store(decisions.marker_array(7, k, {"valid": True, "kind": "pick", "target": {"valid": True, "point": [1, 2, 3]}},
                                  {"action": "search_scene_frame", "frame": 3, "point": [0.5, 0.5, 0.5]}, state,
                                  {"object_position": [1, 1, 1], "object": "bäll", "goal_position": [2, 2, 0]}),
           decisions.MARKERS_TYPE)


def _rerun_binary() -> str:
    return console_tool("rerun", "rerun-sdk")


def test_rerun_mcap_convert_builds_the_robot_from_robot_description(synthetic_log: Path, tmp_path: Path) -> None:
    from rerun.chunk import RrdReader
    rrd = tmp_path / "native.rrd"
    subprocess.run([_rerun_binary(), "mcap", "convert", str(synthetic_log), "-o", str(rrd)], check=True,
                   capture_output=True, timeout=120)
    import warnings
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        reader = RrdReader(rrd)
    [rec] = reader.recordings()
    geometry: dict[str, set[str]] = {}
    for chunk in reader.stream(store=rec):
        if "_geometries/" in chunk.entity_path:
            kinds = geometry.setdefault(chunk.entity_path, set())
            for f in chunk.to_record_batch().schema:
                arch = (f.metadata or {}).get(b"rerun:archetype")
                if arch:
                    kinds.add(arch.decode().rsplit(".", 1)[-1])
    links = {p.split("/")[3] for p in geometry if p.startswith("/fetch/visual_geometries/")}
    # Every link of our fetch.urdf with a visual, drawn as Rerun primitives.
    import xml.etree.ElementTree as ET
    urdf_links = {ln.get("name") for ln in ET.parse(FETCH_URDF).getroot().iter("link") if ln.find("visual") is not None}
    assert links == urdf_links
    assert {"Boxes3D", "Cylinders3D"} <= set().union(*geometry.values())


def test_converted_bags_carry_their_own_robot_description_else_ours(tmp_path: Path) -> None:
    from owmm_logs import rosmsg
    from recorders.rosbag import ConvertOptions, convert
    from tests.bagmaker import BagSpec, write_bag
    own = '<?xml version="1.0"?>\n<robot name="fetch"><link name="base_link"/></robot>\n'
    for name, spec, want in (("plain", BagSpec(), FETCH_URDF.read_text()),
                             ("own", BagSpec(robot_description=own), own),
                             ("agent", BagSpec(rgb="jpeg", agent=True), FETCH_URDF.read_text())):
        out = tmp_path / f"{name}.mcap"
        convert([write_bag(tmp_path / name, spec)], out, ConvertOptions(progress=False))
        with EpisodeReader(out) as r:
            [msg] = r.episode_messages(contract.ROBOT_DESCRIPTION)
            assert rosmsg.deserialize(msg.data, "std_msgs/msg/String").data == want
            steps = list(r)
        topics = _topics(out)
        if name == "agent":     # the robot's own answers are drawn like recorded ones
            assert topics[contract.ANNOTATIONS] == topics[contract.MARKERS] == len(steps) == 3
            got = _mcap_ros2(out)
            for (_t, ann), step in zip(got[contract.ANNOTATIONS], steps):
                labels = [x.text for x in ann.texts]
                assert step.action is not None
                assert any(lb.startswith(f"model: {step.action['kind']}") for lb in labels)
        else:                   # keyframes: no answer to draw
            assert contract.ANNOTATIONS not in topics and contract.MARKERS not in topics


@pytest.mark.parametrize("action, truth", [
    ({"valid": True, "kind": "pick", "box": ["a", 1, 2, 3], "target": {"valid": True, "point": [1, "x", 2]}},
     {"action": "pick", "box": [1, 2, float("nan"), 4], "point": "here"}),
    ({"valid": True, "kind": None, "box": [1, 2, 3], "target": "nowhere"}, {"action": 7, "frame": [1]}),
    ({"valid": False}, None),
    ({"valid": True, "kind": "pick", "box": [10**400, 0, 1, 1], "target": {"valid": True, "point": [10**400, 0, 0]}},
     {"action": "pick", "box": [0, 0, 10**400, 1], "point": [0, 10**400, 0]}),      # ints beyond a double
])
def test_odd_records_are_drawn_as_far_as_they_go_and_never_raise(action: dict, truth: dict | None) -> None:
    k = Intrinsics(64, 48, 32.0, 32.0, 32.0, 24.0)
    state = decisions.DecisionState({1: np.eye(4)}, None)
    ann = _store(decisions.image_annotations(1, k, action, truth), decisions.ANNOTATIONS_TYPE)
    arr = _store(decisions.marker_array(1, k, action, truth, state, {"object_position": [1, 2]}),
                 decisions.MARKERS_TYPE)
    assert not ann.points and not ann.circles and ann.texts          # no usable box: text lines only
    assert {m.ns for m in arr.markers} == {"", "scene_frames", "scene_frame_labels"}


def test_a_camera_model_that_is_not_finite_draws_no_annotations() -> None:
    from owmm_logs import rosmsg
    stamp = 1_000
    inputs = {contract.RGB: (stamp, rosmsg.compressed_image(stamp, contract.CAMERA_FRAME, "png", b"\x89PNG")),
              contract.CAMERA_INFO: (stamp, rosmsg.camera_info(stamp, contract.CAMERA_FRAME,
                                                               Intrinsics(64, 48, float("nan"), 32.0, 32.0, 24.0))),
              contract.ACTION: (stamp, json.dumps({"valid": True, "kind": "pick", "box": [0, 0, 500, 500]}))}
    state = decisions.DecisionState({1: np.eye(4)}, None)
    out = decisions.step_messages(inputs, {"action": "pick", "box": [0, 0, 10, 10]}, state, {})
    assert [topic for topic, _t, _m in out] == [contract.MARKERS]
    arr = _store(out[0][2], decisions.MARKERS_TYPE)
    assert all(np.isfinite([c for m in arr.markers for p in m.points for c in (p.x, p.y, p.z)]))
    assert "scene_frames" not in {m.ns for m in arr.markers}      # frusta need the camera model

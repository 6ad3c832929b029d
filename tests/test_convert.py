"""`owmm convert`: ROS 1 and ROS 2 bags written with rosbags' writers become conforming
episode logs with the right frames, depth, intrinsics, poses and joint states."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TypeVar

import cv2
import numpy as np
import pytest

from owmm_cli.main import main
from owmm_logs import contract, rosmsg
from owmm_logs.check import check_log
from owmm_logs.digest import sha256_hex
from owmm_logs.reader import EpisodeReader
from recorders.rosbag import ConvertOptions, convert
from tests.bagmaker import (
    AGENT_FRAMES,
    CAMERA_FRAME,
    NS,
    T0,
    BagSpec,
    camera_pose,
    depth_mm,
    jpeg_of,
    rgb_pixels,
    write_bag,
)
from tests.conftest import run_owmm
from tests.view_support import rrd_verify

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


FORMATS = ("ros1", "ros2-mcap", "ros2-sqlite3")


def bag_path(tmp: Path, name: str, fmt: str) -> Path:
    return tmp / (f"{name}.bag" if fmt == "ros1" else name)


def make(tmp: Path, name: str, **kw: object) -> Path:
    spec = BagSpec(**kw)  # type: ignore[arg-type]  # the tests give BagSpec's own fields
    return write_bag(bag_path(tmp, name, spec.fmt), spec)


def conv(bag: Path | list[Path], out: Path, **opts: object):
    return convert(bag if isinstance(bag, list) else [bag], out, ConvertOptions(progress=False, **opts))  # type: ignore[arg-type]  # the tests give ConvertOptions' own fields


def frame_of(stamp_ns: int, fps: float = 5.0) -> int:
    return int(round((stamp_ns - T0) * fps / NS))


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as e:
        main(list(argv))
    out, err = capsys.readouterr()
    return int(e.value.code or 0), out, err


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_bag_format_converts_to_a_conforming_log(fmt: str, tmp_path: Path) -> None:
    bag = make(tmp_path, "run", fmt=fmt, fps=3.0)          # frames fall between tf samples
    out = tmp_path / "run.mcap"
    report = conv(bag, out, steps="every:1")
    assert report.kind == ("rosbag1" if fmt == "ros1" else "rosbag2")
    assert check_log(out) == []
    with EpisodeReader(out) as r:
        assert r.episode.source == "rosbag" and r.episode.robot == "fetch"
        assert len(r) == report.steps == 6
        for step in r:
            t = _present(step.rgb_stamp_ns)
            k = frame_of(t, 3.0)
            assert k == 3 * step.index and step.outcome == "keyframe"       # one frame a second
            assert np.array_equal(_present(step.rgb), rgb_pixels(k, 64, 48))            # lossless PNG of frame k
            assert step.rgb_format == "png"
            assert np.allclose(_present(step.depth), depth_mm(k, 64, 48) / 1000.0)      # the depth of the same instant
            assert step.intrinsics is not None and step.intrinsics.fx == 32.0
            assert step.camera_frame == CAMERA_FRAME
            # The pose is tf interpolated at the image stamp: the true camera pose.
            assert np.allclose(_present(step.camera_pose), camera_pose((t - T0) / NS), atol=1e-9)
            js = step.joint_state
            assert js is not None and js.names[0] == "torso_lift_joint"
            assert step.record["sync"]["depth_skew_ns"] == 0
        frames = r.scene_frames
        assert [f.index for f in frames] == list(range(1, 9))
        for f in frames:     # scene frames are posed tour frames
            assert np.allclose(f.pose, camera_pose((f.stamp_ns - T0) / NS), atol=1e-9)
        assert {c.topic for c in r.channels()} >= {contract.RGB, contract.DEPTH, contract.CAMERA_INFO, contract.TF,
                                                   contract.TF_STATIC, contract.JOINT_STATES, contract.STEP, "/map"}


def test_camera_info_keeps_the_recorded_calibration_from_ros1_field_names(tmp_path: Path) -> None:
    out = tmp_path / "o.mcap"
    conv(make(tmp_path, "r", fmt="ros1"), out)
    with EpisodeReader(out) as r:
        step = r.step(0)
        m = rosmsg.deserialize(step.topic_messages(contract.CAMERA_INFO)[0].data, "sensor_msgs/msg/CameraInfo")
        assert list(m.d) == [0.01, -0.02, 0.0, 0.0, 0.0] and m.distortion_model == "plumb_bob"
        assert m.p[0] == 32.0 and m.header.frame_id == CAMERA_FRAME


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "mono8"])
def test_raw_rgb_encodings_become_lossless_png(encoding: str, tmp_path: Path) -> None:
    out = tmp_path / "o.mcap"
    conv(make(tmp_path, "r", rgb=encoding), out, steps="every:2")
    with EpisodeReader(out) as r:
        for step in r:
            k = frame_of(_present(step.rgb_stamp_ns))
            want = rgb_pixels(k, 64, 48)
            assert step.rgb_format == "png" and _present(step.rgb_bytes).startswith(b"\x89PNG")
            if encoding == "mono8":
                gray = cv2.cvtColor(want, cv2.COLOR_RGB2GRAY)
                assert np.array_equal(_present(step.rgb), np.dstack([gray] * 3))
            else:
                assert np.array_equal(_present(step.rgb), want)


@pytest.mark.parametrize("fmt", ["jpeg", "png"])
def test_compressed_rgb_is_kept_byte_for_byte(fmt: str, tmp_path: Path) -> None:
    out = tmp_path / "o.mcap"
    report = conv(make(tmp_path, "r", fmt="ros1", rgb=fmt), out, steps="every:2")
    assert report.topics["rgb"] == "/head_camera/rgb/image_raw/compressed"
    with EpisodeReader(out) as r:
        for step in r:
            k = frame_of(_present(step.rgb_stamp_ns))
            want = rgb_pixels(k, 64, 48)
            ok, enc = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", cv2.cvtColor(want, cv2.COLOR_RGB2BGR))
            assert step.rgb_format == fmt and step.rgb_bytes == enc.tobytes()


@pytest.mark.parametrize("depth,encoding,atol", [("16UC1", "16UC1", 0.0), ("32FC1", "32FC1", 1e-6),
                                                 ("compressedDepth16", "16UC1", 0.0),
                                                 ("compressedDepth32", "32FC1", 2e-3)])
def test_depth_encodings_reach_the_contract_units(depth: str, encoding: str, atol: float, tmp_path: Path) -> None:
    out = tmp_path / "o.mcap"
    report = conv(make(tmp_path, "r", fmt="ros2-mcap", depth=depth), out, steps="every:2")
    assert report.topics["depth"].endswith("compressedDepth") == depth.startswith("compressed")
    assert check_log(out) == []
    with EpisodeReader(out) as r:
        for step in r:
            m = rosmsg.deserialize(step.topic_messages(contract.DEPTH)[0].data, "sensor_msgs/msg/Image")
            assert m.encoding == encoding
            want = depth_mm(frame_of(_present(step.rgb_stamp_ns)), 64, 48)
            if encoding == "16UC1":     # millimetres, exactly
                assert np.array_equal(np.frombuffer(bytes(m.data), "<u2").reshape(48, 64), want)
            else:
                assert np.allclose(_present(step.depth), want / 1000.0, atol=atol, rtol=0)


def test_each_frame_takes_the_nearest_depth_and_counts_violations(tmp_path: Path) -> None:
    bag = make(tmp_path, "lag", depth_lag_s=0.03)
    report = conv(bag, tmp_path / "a.mcap", steps="every:1")
    assert report.counts["depth_out_of_tolerance"] == 0 and not report.warnings
    with EpisodeReader(tmp_path / "a.mcap") as r:
        assert {s.record["sync"]["depth_skew_ns"] for s in r} == {30_000_000}
    report = conv(bag, tmp_path / "b.mcap", steps="every:1", depth_tolerance_s=0.02)
    assert report.counts["depth_out_of_tolerance"] == report.steps == 6
    assert any("no depth image within 20 ms" in w for w in report.warnings)


def test_tf_extrapolation_is_counted_against_the_stated_tolerance(tmp_path: Path) -> None:
    bag = make(tmp_path, "tf", tf_until_s=2.5)
    report = conv(bag, tmp_path / "a.mcap", steps="every:1")
    # tf (20 Hz, up to 2.6 s; map→odom at 2 Hz up to 3.0 s): frames at 3, 4, 5 s extrapolate.
    assert report.counts["tf_out_of_tolerance"] == 3
    assert any("outside the tf data" in w for w in report.warnings)
    assert "camera pose from tf within 100 ms: 3/6" in "\n".join(report.lines())
    report = conv(bag, tmp_path / "b.mcap", steps="every:1", tf_tolerance_s=10.0)
    assert report.counts["tf_out_of_tolerance"] == 0


def test_odometry_stands_in_for_missing_odom_tf_and_a_missing_map_frame_is_odom(tmp_path: Path) -> None:
    out = tmp_path / "o.mcap"
    conv(make(tmp_path, "odom", odom_in_tf=False), out, steps="every:2")
    with EpisodeReader(out) as r:
        for step in r:
            assert np.allclose(_present(step.camera_pose), camera_pose((_present(step.rgb_stamp_ns) - T0) / NS), atol=1e-9)
    report = conv(make(tmp_path, "nomap", map_frame=False), out, steps="every:2", overwrite=True)
    assert any("tf has no 'map' frame" in w for w in report.warnings)
    with EpisodeReader(out) as r:
        step = r.step(0)
        from tests.bagmaker import T_BASE_CAMERA, base_pose
        assert np.allclose(_present(step.camera_pose), base_pose(0.0) @ T_BASE_CAMERA, atol=1e-9)


def test_steps_at_listed_times_and_scene_frames_from_the_tour(tmp_path: Path) -> None:
    bag = make(tmp_path, "r")
    times = tmp_path / "times.txt"
    times.write_text("# seconds from the start\n0.5\n2.01\n2.02   # the same frame twice\n"
                     f"{T0 + 4 * NS}ns\n99\n")
    report = conv(bag, tmp_path / "o.mcap", steps=f"times:{times}", scene_frames="every:2.5")
    assert report.counts["skipped_step_times"] == 1             # 99 s is past the end
    with EpisodeReader(tmp_path / "o.mcap") as r:
        # The recording starts 0.1 s before the first frame (tf is recorded from T0 - 0.5 s).
        starts = [_present(s.rgb_stamp_ns) for s in r]
        assert [frame_of(t) for t in starts] == [0, 8, 20]
        assert [frame_of(f.stamp_ns) for f in r.scene_frames] == [0, 12, 25]
    report = conv(bag, tmp_path / "p.mcap", steps="every:0.6", scene_frames="spread:3")
    assert report.steps == 10 and report.scene_frames == 3


def test_labels_become_step_ground_truth(tmp_path: Path) -> None:
    labels = tmp_path / "labels.toml"
    labels.write_text('task = "Move the red mug from the oak dining table to the white sofa."\n'
                      'episode_id = "lab_0001"\n'
                      '[[steps]]\ntime = 1.0\naction = "search_scene_frame"\nframe = 3\n'
                      '[[steps]]\ntime = 3.0\naction = "pick"\nbox = [[100, 200, 300, 400]]\nnote = "mug"\n')
    out = tmp_path / "o.mcap"
    report = conv(make(tmp_path, "r"), out, steps=f"times:{labels}", labels=labels)
    assert report.steps == 2 and check_log(out) == []
    with EpisodeReader(out) as r:
        assert r.episode.task.startswith("Move the red mug") and r.episode.episode_id == "lab_0001"
        gts = [s.ground_truth for s in r]
        assert _present(gts[0]).action == "search_scene_frame" and _present(gts[0]).frame == 3
        assert _present(gts[1]).action == "pick" and _present(gts[1]).box == (100.0, 200.0, 300.0, 400.0)
        assert _present(gts[1]).extra == {"note": "mug"}


def test_json_labels_by_index(tmp_path: Path) -> None:
    labels = tmp_path / "labels.json"
    labels.write_text(json.dumps([{"index": 1, "action": "nav_to_point", "box": [10, 20, 30, 40]}]))
    out = tmp_path / "o.mcap"
    conv(make(tmp_path, "r"), out, labels=labels, task="Move it.")
    with EpisodeReader(out) as r:
        assert [s.ground_truth.action if s.ground_truth else None for s in r] == [None, "nav_to_point", None]
        assert r.episode.task == "Move it."


def test_split_ros1_recording_converts_like_one_bag(tmp_path: Path) -> None:
    whole = make(tmp_path, "whole", fmt="ros1")
    parts = [make(tmp_path, f"part_{i}", fmt="ros1", window=w)
             for i, w in enumerate([(float("-inf"), 2.9), (2.9, float("inf"))])]
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    conv(whole, a, steps="every:1", episode_id="x")
    report = conv(parts, b, steps="every:1", episode_id="x")
    assert len(report.inputs) == 2 and check_log(b) == []
    with EpisodeReader(a) as ra, EpisodeReader(b) as rb:
        assert [s.messages for s in ra] == [s.messages for s in rb]
        assert [f.data for f in ra.scene_frames] == [f.data for f in rb.scene_frames]
        assert rb.episode.extra["bag"]["files"] == ["part_0.bag", "part_1.bag"]


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap"])
def test_types_known_only_from_the_bag_do_not_stop_a_conversion(fmt: str, tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    bag = make(tmp_path, "custom", fmt=fmt, custom=True)
    with AnyReader([bag]) as r:          # the custom type is described by the bag alone
        conn = next(c for c in r.connections if c.topic == "/battery")
        assert conn.msgdef.data and "charge_percent" in conn.msgdef.data
    out = tmp_path / "o.mcap"
    report = conv(bag, out)
    assert report.steps == 3 and not report.warnings and check_log(out) == []


def test_the_same_bag_gives_the_same_bytes(tmp_path: Path) -> None:
    bag = make(tmp_path, "r", fmt="ros1")
    conv(bag, tmp_path / "a.mcap", episode_id="e")
    (tmp_path / "sub").mkdir()
    conv(bag, tmp_path / "sub" / "b.mcap", episode_id="e")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "sub" / "b.mcap").read_bytes()


def test_agent_topics_recorded_on_the_robot_make_the_steps(tmp_path: Path) -> None:
    spec = dict(fmt="ros2-mcap", rgb="jpeg", agent=True)
    out = tmp_path / "o.mcap"
    report = conv(make(tmp_path, "agent", **spec), out)
    assert report.steps_mode == "agent" and report.scene_mode == "recorded"
    assert report.steps == 3 and report.scene_frames == 8 and not report.warnings
    assert check_log(out) == []          # incl. the request digests against the logged bytes
    with EpisodeReader(out) as r:
        assert len(r.scene_frames) == 8 and r.scene_frames[0].data == jpeg_of(31, BagSpec(**spec))  # type: ignore[arg-type]  # spec holds BagSpec's own fields
        for step, k in zip(r, AGENT_FRAMES):
            assert frame_of(_present(step.rgb_stamp_ns)) == k                   # the frame the request names
            assert step.request is not None and step.response and step.action is not None
            ego = step.request["images"][-1]     # points at the logged frame, same bytes
            rgb_msg = step.topic_messages(contract.RGB)[0]
            assert (ego["topic"], ego["stamp_ns"]) == (contract.RGB, rgb_msg.log_time)
            assert ego["sha256"] == sha256_hex(_present(step.rgb_bytes))
            assert step.model == "owmm-vlm-8b" and step.record["latency_s"] == 0.5
            assert step.record["recorded"] == {"battery": 80}
        assert _present(r.step(0).action)["kind"] == "search_scene_frame"


def test_agent_steps_are_asked_for_but_absent(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = cli(capsys, "convert", str(make(tmp_path, "r")), "-o", str(tmp_path / "o.mcap"), "--steps", "agent")
    assert code == 2 and "no agent requests" in err and len(err.strip().splitlines()) == 1


def test_cli_end_to_end_passes_check_and_prints_json(tmp_path: Path) -> None:
    bag = make(tmp_path, "run", fmt="ros1")
    out = tmp_path / "out" / "run.mcap"
    p = run_owmm("convert", str(bag), "-o", str(out), "--steps", "every:1.5", "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["steps"] == 4 and rep["format"] == "rosbag1" and rep["missing"] == [] and p.stderr == ""
    chk = run_owmm("check", str(out))
    assert chk.returncode == 0 and "ok" in chk.stdout
    assert not list(out.parent.glob("*.part*"))


def test_help_answers(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = cli(capsys, "convert", "--help")
    assert code == 0
    for opt in ("--profile", "--map", "--steps", "--scene-frames", "--labels", "--strict", "every:SECONDS", "spread:N"):
        assert opt in out


def test_progress_bar_shows_on_a_terminal(tmp_path: Path) -> None:
    import io

    from rich.console import Console

    from owmm_cli.progress import CONVERT, ProgressBar
    from recorders.rosbag.bag import open_bag
    from recorders.rosbag.index import build_index
    from recorders.rosbag.progress import Bar
    from recorders.rosbag.topicmap import FETCH
    buf = io.StringIO()
    with open_bag([make(tmp_path, "r")]) as bag, \
            ProgressBar(CONVERT, console=Console(file=buf, force_terminal=True, width=100)) as shown:
        ix = build_index(bag, FETCH, Bar(shown))
    assert ix.rgb is not None and len(ix.rgb.frames) == 30
    assert "reading" in buf.getvalue()


def test_converted_logs_open_in_the_viewer_and_replay_scores_real_frames(tmp_path: Path) -> None:
    labels = tmp_path / "labels.toml"
    labels.write_text('task = "Move the red mug from the oak dining table to the white sofa."\n'
                      '[[steps]]\ntime = 1.0\naction = "search_scene_frame"\nframe = 3\n'
                      '[[steps]]\ntime = 3.0\naction = "pick"\nbox = [100, 200, 300, 400]\n'
                      '[[steps]]\ntime = 5.0\naction = "place"\nbox = [500, 500, 700, 700]\n')
    log = tmp_path / "lab.mcap"
    conv(make(tmp_path, "lab", fmt="ros1"), log, steps=f"times:{labels}", labels=labels)
    rrd = tmp_path / "lab.rrd"
    p = run_owmm("view", str(log), "--save", str(rrd))
    assert p.returncode == 0, p.stderr
    assert rrd.stat().st_size > 10_000 and "3 steps" in p.stdout
    rrd_verify(rrd)

    run = tmp_path / "run"
    p = run_owmm("replay", str(log), "-m", "oracle", "-o", str(run), "--no-progress", "--json")
    assert p.returncode == 0, p.stderr
    metrics = json.loads((run / "summary.json").read_text())["by_scene"]["real"]["metrics"]
    assert metrics["decision_making"] == {"correct": 3, "count": 3, "rate": 1.0, "ci95": [1.0, 1.0]}
    assert metrics["image_retrieval"]["count"] == 1 and metrics["grounding"]["object"]["count"] == 1


def test_agent_requests_whose_images_the_log_cannot_reproduce_are_reported(tmp_path: Path) -> None:
    # The robot sent JPEG frames but recorded only the raw stream: the log's PNG differs.
    out = tmp_path / "o.mcap"
    report = conv(make(tmp_path, "agent_raw", fmt="ros1", rgb="rgb8", agent=True), out)
    assert report.steps_mode == "agent" and report.steps == 3
    assert any("3 agent request(s) name image bytes the log does not hold" in w for w in report.warnings)
    codes = {v.code for v in check_log(out)}
    assert codes == {"digest"}                 # only the drift, which `owmm replay` will name too


def test_ros2_bag_without_embedded_definitions_uses_the_humble_types(tmp_path: Path) -> None:
    import sqlite3
    bag = make(tmp_path, "nodefs", fmt="ros2-sqlite3")
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as con:            # as rosbag2 before Iron wrote them
        con.execute("DELETE FROM message_definitions")
    from rosbags.highlevel import AnyReader, AnyReaderError
    with pytest.raises(AnyReaderError, match="no type definitions"), AnyReader([db]):
        pass
    out = tmp_path / "o.mcap"
    report = conv(bag, out, steps="every:2")
    assert report.steps == 3 and check_log(out) == []

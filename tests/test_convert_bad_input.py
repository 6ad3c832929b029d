"""`owmm convert` on partial and bad input: a bag lacking contract topics converts what it
has and warns (exit 0; `--strict` makes it an error); an unreadable, empty or corrupt bag
or a malformed option is one clear line on stderr and exit 2, and leaves no output."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag2 import Writer as Writer2

from owmm_logs.check import check_log
from owmm_logs.reader import EpisodeReader
from tests.bagmaker import BagSpec, write_bag
from tests.test_convert import cli, make


def _one_line_error(code: int, err: str, *needles: str) -> str:
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("owmm: error: ")
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _warnings(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("owmm: warning: ")]


@pytest.mark.parametrize("lack,role,check_ok", [
    ({"depth": None}, "depth", False),
    ({"camera_info": False}, "camera_info", False),
    ({"joint_states": False}, "joint_states", True),
    ({"tf": False, "tf_static": False, "odom": False}, "tf", False),
])
def test_missing_contract_topics_convert_what_there_is_and_warn(
        lack: dict[str, object], role: str, check_ok: bool, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    bag = make(tmp_path, "partial", **lack)
    out = tmp_path / "o.mcap"
    code, stdout, err = cli(capsys, "convert", str(bag), "-o", str(out))
    # Only a log without joint states still conforms (the keyframe subset needs the rest);
    # one that fails `owmm check` is kept, named with its violations, and exits 1.
    assert code == (0 if check_ok else 1), err
    warnings = _warnings(err)
    assert any("the bag lacks" in w and role in w for w in warnings), err
    with EpisodeReader(out) as r:
        assert len(r) == 3 and all(s.rgb is not None for s in r)
        assert r.episode.extra["conversion"]["missing"] == [role]
    assert (check_log(out) == []) == check_ok
    violations = [ln for ln in err.splitlines() if ln.startswith(f"owmm: {out}: check: ")]
    assert bool(violations) != check_ok and ("owmm check: ok" in stdout) == check_ok

    strict = tmp_path / "strict.mcap"
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(strict), "--strict")
    _one_line_error(code, err, "--strict", "the bag lacks", role)
    assert not strict.exists() and not list(tmp_path.glob("*.part*"))


def test_no_tf_means_no_poses_and_no_scene_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = make(tmp_path, "notf", tf=False, tf_static=False, odom=False)
    out = tmp_path / "o.mcap"
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(out))
    # A keyframe log needs /tf: it is written, and fails `owmm check` (exit 1).
    assert code == 1 and any("no scene frames" in w for w in _warnings(err)), err
    assert "check: [topic] required topic /tf is missing" in err
    with EpisodeReader(out) as r:
        assert r.scene_frames == [] and r.step(0).camera_pose is None


@pytest.mark.parametrize("spec", [
    BagSpec(rgb=None),                                     # no camera at all
    BagSpec(fmt="ros1", rgb=None, depth=None, camera_info=False),
])
def test_a_bag_without_a_camera_has_nothing_to_convert(spec: BagSpec, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / ("nocam.bag" if spec.fmt == "ros1" else "nocam"), spec)
    out = tmp_path / "o.mcap"
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(out))
    line = _one_line_error(code, err, "nothing to convert: no camera topic", "/head_camera/rgb/image_raw",
                           "/joint_states")    # it lists what the bag does have
    assert "--map" in line and not out.exists()


@pytest.mark.parametrize("map_text,lack", [
    ('[topics]\nrgb = "/camera/color/image_raw"\n', "an rgb topic the bag has: its topics.rgb is /camera/color/image_raw"),
    ('[frames]\nmap = "odom"\n', "a topics.rgb entry, and the fetch profile's camera topics are not in the bag"),
])
def test_the_map_hint_names_what_the_given_map_lacked(map_text: str, lack: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    bag = make(tmp_path, "cam", rgb_topic="/realsense/color")
    mp = tmp_path / "mine.toml"
    mp.write_text(map_text)
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(tmp_path / "o.mcap"), "--map", str(mp))
    line = _one_line_error(code, err, "nothing to convert: no camera topic", "/realsense/color",
                           f"--map {mp} lacks {lack}")
    assert "map the camera with --map MAP.toml" not in line


def test_a_camera_topic_of_the_wrong_type_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = make(tmp_path, "wrong", rgb=None, depth=None, custom=True)
    mp = tmp_path / "map.toml"
    mp.write_text('[topics]\nrgb = "/battery"\n')
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(tmp_path / "o.mcap"), "--map", str(mp))
    _one_line_error(code, err, "nothing to convert", "/battery is fetch_lab_msgs/msg/BatteryState")


def test_a_topic_map_points_at_other_topics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = make(tmp_path, "cam", rgb_topic="/camera/color/image_raw")
    mp = tmp_path / "realsense.toml"
    mp.write_text('profile = "fetch"\n[topics]\nrgb = ["/camera/color/image_raw"]\n[frames]\nmap = "map"\n')
    out = tmp_path / "o.mcap"
    code, stdout, err = cli(capsys, "convert", str(bag), "-o", str(out), "--map", str(mp))
    assert code == 0 and "rgb=/camera/color/image_raw" in stdout and not _warnings(err)
    assert check_log(out) == []


def test_unsupported_image_encoding(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    path = tmp_path / "yuv"
    with Writer2(path, version=9) as w:
        c = w.add_connection("/head_camera/rgb/image_raw", "sensor_msgs/msg/Image", typestore=ts)
        img = T["sensor_msgs/msg/Image"](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=1, nanosec=0), frame_id="cam"), height=2, width=2, encoding="yuv422", is_bigendian=0, step=4,
            data=np.zeros(8, np.uint8))
        w.write(c, 1_000_000_000, ts.serialize_cdr(img, "sensor_msgs/msg/Image"))
    code, _, err = cli(capsys, "convert", str(path), "-o", str(tmp_path / "o.mcap"))
    _one_line_error(code, err, "/head_camera/rgb/image_raw", "'yuv422' is not supported")


def _corrupt(src: Path, dst: Path, at: float, zeros: int = 4096) -> Path:
    data = bytearray(src.read_bytes())
    i = int(len(data) * at)
    data[i:i + zeros] = bytes(zeros)
    dst.write_bytes(data)
    return dst


def test_unreadable_empty_and_corrupt_bags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ros1 = make(tmp_path, "good", fmt="ros1")
    ros2 = make(tmp_path, "good2", fmt="ros2-mcap")
    mcap = next(ros2.glob("*.mcap"))
    (tmp_path / "empty.bag").write_bytes(b"")
    (tmp_path / "junk.bag").write_bytes(bytes(range(256)) * 50)
    (tmp_path / "cut.bag").write_bytes(ros1.read_bytes()[: ros1.stat().st_size // 2])
    (tmp_path / "cut.mcap").write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    (tmp_path / "plain_dir").mkdir()
    (tmp_path / "notes.txt").write_text("not a bag")
    empty2 = tmp_path / "empty2"
    with Writer2(empty2, version=9):
        pass
    cases = {
        "empty.bag": "empty file",
        "junk.bag": "unreadable bag",
        "cut.bag": "rosbag reindex",
        "cut.mcap": "unreadable bag",
        "plain_dir": "no metadata.yaml",
        "notes.txt": "not a rosbag",
        "missing.bag": "no such file",
        "empty2": "empty bag: it holds no messages",
    }
    for name, needle in cases.items():
        out = tmp_path / f"{name}.out.mcap"
        code, _, err = cli(capsys, "convert", str(tmp_path / name), "-o", str(out))
        line = _one_line_error(code, err, needle)
        assert str(tmp_path / name) in line and not out.exists()


def test_damaged_chunks_are_one_line_never_a_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Damage in the middle of a bag: rosbags may fail anywhere; we report it in one line."""
    ros1 = make(tmp_path, "good", fmt="ros1")
    mcap = next(make(tmp_path, "good2", fmt="ros2-mcap").glob("*.mcap"))
    failures = 0
    for src in (ros1, mcap):
        for at in (0.0, 0.1, 0.35, 0.6, 0.9, 0.999):
            bad = _corrupt(src, tmp_path / f"bad{src.suffix}", at, zeros=256)
            code, _, err = cli(capsys, "convert", str(bad), "-o", str(tmp_path / "o.mcap"), "--overwrite")
            assert code in (0, 2) and "Traceback" not in err
            if code == 2:
                _one_line_error(code, err, str(bad))
                failures += 1
    assert failures >= 4         # the headers and indexes at least are checked


def test_mixed_and_repeated_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, b = make(tmp_path, "a", fmt="ros1"), make(tmp_path, "b", fmt="ros2-mcap")
    code, _, err = cli(capsys, "convert", str(a), str(b), "-o", str(tmp_path / "o.mcap"))
    _one_line_error(code, err, "cannot mix ROS 1 .bag files and ROS 2 bags")
    code, _, err = cli(capsys, "convert", str(a), str(a), "-o", str(tmp_path / "o.mcap"))
    _one_line_error(code, err, "the same input is given twice")
    code, _, err = cli(capsys, "convert", str(a), "-o", str(a))
    _one_line_error(code, err, "would overwrite an input")
    code, _, err = cli(capsys, "convert", str(a), "-o", str(tmp_path))
    _one_line_error(code, err, "is a directory")


def test_a_split_file_that_is_damaged_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = make(tmp_path, "p0", fmt="ros1", window=(float("-inf"), 3.0))
    b = tmp_path / "p1.bag"
    b.write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    code, _, err = cli(capsys, "convert", str(a), str(b), "-o", str(tmp_path / "o.mcap"))
    line = _one_line_error(code, err, "unreadable bag")
    assert line.startswith(f"owmm: error: {b}:")


@pytest.mark.parametrize("args,needle", [
    (["--steps", "every:0"], "positive number of seconds"),
    (["--steps", "every"], "expected auto | agent | every:SECONDS | times:FILE"),
    (["--steps", "sometimes"], "expected auto"),
    (["--steps", "times:/nonexistent/t.txt"], "no such times file"),
    (["--scene-frames", "spread:0"], "positive number of frames"),
    (["--scene-frames", "agent"], "expected auto | spread:N"),
    (["--profile", "pr2"], "--profile 'pr2': unknown profile (known: fetch)"),
    (["--map", "/nonexistent/map.toml"], "no such topic map"),
    (["--labels", "/nonexistent/l.json"], "no such labels file"),
    (["--depth-tolerance", "-1"], "--depth-tolerance must be ≥ 0"),
])
def test_malformed_options(args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = make(tmp_path, "r", seconds=1.0)
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(tmp_path / "o.mcap"), *args)
    _one_line_error(code, err, needle)


@pytest.mark.parametrize("name,text,needle", [
    ("bad.toml", "[topics\n", "not valid TOML"),
    ("role.toml", '[topics]\ncolour = "/c"\n', "unknown role topics.colour"),
    ("type.toml", "[topics]\nrgb = 3\n", "topics.rgb must be a topic name"),
    ("frames.toml", '[frames]\nbase = "b"\n', "[frames] takes only"),
    ("key.toml", 'robots = "x"\n', "unknown key(s) robots"),
])
def test_malformed_topic_maps(name: str, text: str, needle: str, tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / name).write_text(text)
    bag = make(tmp_path, "r", seconds=1.0)
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(tmp_path / "o.mcap"), "--map", str(tmp_path / name))
    _one_line_error(code, err, str(tmp_path / name), needle)


@pytest.mark.parametrize("name,text,needle", [
    ("a.json", '{"steps": [{"action": "fly"}]}', "action 'fly' is not one of"),
    ("b.json", '{"steps": [{"action": "pick", "box": [5, 5, 1, 1]}]}', "is not x1 < x2"),
    ("c.json", '{"steps": [{"action": "search_scene_frame"}]}', "needs a 1-based 'frame'"),
    ("d.json", '{"steps": [{"action": "pick", "box": [1, 1, 5, 5], "index": 7}]}', "labels step 7, but"),
    ("e.json", '{"steps": [{"action": "search_scene_frame", "frame": 9}]}', "scene frame 9, but the log has 8"),
    ("f.json", '{"steps": [{"action": "pick"}]}', "needs a 'box'"),
    ("g.json", "{not json", "not valid JSON"),
    ("h.toml", 'task = 1\n', "'task' must be a string"),
    ("i.json", '{"steps": [{"index": 0, "action": "place", "box": [1, 1, 5, 5]},'
               ' {"index": 0, "action": "place", "box": [1, 1, 5, 5]}]}', "labelled twice"),
])
def test_malformed_labels(name: str, text: str, needle: str, tmp_path: Path,
                          capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / name).write_text(text)
    bag = make(tmp_path, "r")
    out = tmp_path / "o.mcap"
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(out), "--labels", str(tmp_path / name))
    _one_line_error(code, err, str(tmp_path / name), needle)
    assert not out.exists()


@pytest.mark.parametrize("text,needle", [
    ("1.0\nsoon\n", "line 2: 'soon' is not a time"),
    ("-3\n", "must be ≥ 0 seconds"),
    ("# nothing\n", "lists no times"),
])
def test_malformed_times_files(text: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t = tmp_path / "t.txt"
    t.write_text(text)
    code, _, err = cli(capsys, "convert", str(make(tmp_path, "r", seconds=1.0)), "-o", str(tmp_path / "o.mcap"),
                       "--steps", f"times:{t}")
    _one_line_error(code, err, str(t), needle)


def test_tolerance_violations_are_errors_under_strict(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = make(tmp_path, "lag", depth_lag_s=0.08)
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(tmp_path / "a.mcap"))
    assert code == 0 and any("no depth image within 50 ms (worst 80 ms)" in w for w in _warnings(err)), err
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(tmp_path / "b.mcap"), "--strict")
    _one_line_error(code, err, "--strict: depth: 3 of 3 step frame(s)")
    assert not (tmp_path / "b.mcap").exists()


def test_a_chosen_frame_that_does_not_decode_is_left_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = make(tmp_path, "broken", broken_frames=(10,))        # frame 10 is the 2 s keyframe
    out = tmp_path / "o.mcap"
    code, stdout, err = cli(capsys, "convert", str(bag), "-o", str(out), "--scene-frames", "spread:2")
    assert code == 0 and any("does not decode" in w and "no step made of it" in w for w in _warnings(err)), err
    with EpisodeReader(out) as r:
        assert len(r) == 2 and check_log(out) == []
    code, _, err = cli(capsys, "convert", str(bag), "-o", str(tmp_path / "s.mcap"), "--strict")
    _one_line_error(code, err, "--strict", "does not decode")
    assert not (tmp_path / "s.mcap").exists()

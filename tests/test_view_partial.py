"""Logs with less than an agent episode (converted rosbags) and with more (an occupancy map,
task positions), bad input, and a missing robot model."""

from __future__ import annotations

from pathlib import Path

import pytest

from replayers.view import FileSink, ViewOptions, export, robot
from replayers.view import entities as E
from tests.conftest import run_owmm
from tests.view_support import content, owmm_in_process, read_rrd, write_sensor_log


def test_sensor_only_log_shows_what_exists_and_warns_once(tmp_path: Path) -> None:
    log = write_sensor_log(tmp_path / "bag.mcap", steps=4)
    out = tmp_path / "bag.rrd"
    proc = run_owmm("view", str(log), "--save", str(out))
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("owmm: warning:"), proc.stderr
    for part in ("scene frames", "joint states", "planned base path", "per-step scores", "model answer",
                 "model prompt", "parsed action"):
        assert part in lines[0]
    rec = read_rrd(out)
    assert rec.recording_id == "bag-0001"
    assert [t for t, _ in rec[E.EGO_RGB].rows_on("step")] == [0, 1, 2, 3]
    assert "DepthImage" in rec[E.EGO_DEPTH].archetypes
    assert len(rec[E.ROBOT].rows_on("step", "Transform3D:translation")) == 4
    # no answers: the text documents are cleared on every step, never made up
    assert all(v == [] for _, v in rec[E.TEXT_ANSWER].rows_on("step", "TextDocument:text"))
    assert not any(p.startswith(E.SCENE) for p in rec.entities)
    # epoch-stamped logs get a timestamp timeline: its values are the log's own stamps
    times = [t for t, _ in rec[E.EGO_RGB].rows_on("sim_time")]
    assert times[0] == 1_700_000_000 * 1_000_000_000
    # without joint states the arm is posed at zero rather than left unplaced
    assert rec[E.ROBOT_JOINTS].column("Transform3D:child_frame", static=True)


def test_occupancy_map_and_task_positions(tmp_path: Path) -> None:
    extra = {"object": "red apple", "object_position": [1.0, 2.0, 0.8], "goal_receptacle": "sofa",
             "goal_position": [3.0, -1.0, 0.5]}
    log = write_sensor_log(tmp_path / "map.mcap", steps=2, with_map=True, extra=extra)
    report = export(log, FileSink(tmp_path / "map.rrd"))
    assert "occupancy map" not in report.missing and "object/goal positions" not in report.missing
    rec = read_rrd(tmp_path / "map.rrd")
    grid = rec[E.OCCUPANCY]
    assert "GridMap" in grid.archetypes
    assert grid.column("GridMap:cell_size", static=True) == [[pytest.approx(0.1)]]
    fmt = grid.column("GridMap:format", static=True)[0][0]
    assert (fmt["width"], fmt["height"]) == (30, 20)
    obj = rec[E.task_point("object")]
    assert obj.column("Points3D:positions", static=True) == [[[1.0, 2.0, pytest.approx(0.8)]]]
    assert obj.column("Points3D:labels", static=True) == [["object: red apple"]]
    assert E.task_point("goal") in rec.entities and E.task_point("source") not in rec.entities


def test_missing_robot_model_is_skipped_with_the_warning(synthetic_log: Path, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(robot, "URDF_CANDIDATES", (tmp_path / "nowhere.urdf",))
    report = export(synthetic_log, FileSink(tmp_path / "no_robot.rrd"))
    assert "robot model" in (report.warning() or "")
    rec = read_rrd(tmp_path / "no_robot.rrd")
    assert not any(p.startswith(E.ROBOT_MODEL) or p.startswith(E.ROBOT_JOINTS) for p in rec.entities)
    assert E.ROBOT in rec.entities and E.EGO_RGB in rec.entities     # the rest is all there


def test_batching_does_not_change_the_content(synthetic_log: Path, tmp_path: Path) -> None:
    """Chunk boundaries differ with the batch size; the rows do not."""
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    export(synthetic_log, FileSink(a), ViewOptions(batch_steps=3))
    export(synthetic_log, FileSink(b), ViewOptions(batch_steps=256))
    ra, rb = read_rrd(a), read_rrd(b)
    assert content(ra) == content(rb)
    assert sum(len(r.batches) for r in ra.entities.values()) > sum(len(r.batches) for r in rb.entities.values())


@pytest.mark.parametrize("case", ["missing", "not_mcap", "two_sinks", "save_to_dir", "bad_urdf"])
def test_bad_input_one_line_exit_2(case: str, synthetic_log: Path, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    args, needle = {
        "missing": ([str(tmp_path / "none.mcap")], "no such file"),
        "not_mcap": ([str(tmp_path / "junk.mcap")], "not an MCAP file"),
        "two_sinks": ([str(synthetic_log), "--save", str(tmp_path / "a.rrd"), "--spawn"], "choose one of"),
        "save_to_dir": ([str(synthetic_log), "--save", str(tmp_path)], "is a directory"),
        "bad_urdf": ([str(synthetic_log), "--urdf", str(tmp_path / "junk.urdf"), "--save", str(tmp_path / "b.rrd")],
                     "junk.urdf"),
    }[case]
    (tmp_path / "junk.mcap").write_bytes(b"hello world, not a log" * 10)
    (tmp_path / "junk.urdf").write_text("<robot")
    code, _out, err = owmm_in_process(capsys, "view", *args)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("owmm: error:") and needle in lines[0]
    assert not list(tmp_path.glob("*.rrd")) and not list(tmp_path.glob("*.partial"))


def test_help_answers(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _err = owmm_in_process(capsys, "view", "--help")
    assert code == 0
    for option in ("--replay", "--save", "--serve-web", "--spawn", "--urdf", "LOG.rrd", "rrd verify"):
        assert option in out

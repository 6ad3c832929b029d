"""`owmm view --save`: what the .rrd holds, read back with rerun-sdk's own reader (after
`rerun rrd verify`), and that the same log gives the same content."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from owmm_logs import contract
from owmm_logs.reader import EpisodeReader
from replayers.view import entities as E
from replayers.view.context import LOGGED, NEUTRAL
from replayers.view.robot import FRAME_PREFIX
from tests.conftest import run_owmm
from tests.view_support import (
    Recording,
    content,
    lengths,
    read_rrd,
    rrd_compare,
    rrd_verify,
)

SAMPLE = Path(__file__).resolve().parent.parent / "sample_logs" / "demo_episode.mcap"

PER_STEP = {  # entity → archetype with exactly one row per step on the `step` timeline
    E.EGO_RGB: "EncodedImage", E.EGO_DEPTH: "DepthImage", E.EGO_ACTION: "Boxes2D", E.EGO_TARGET: "Points2D",
    E.EGO_TRUTH: "Boxes2D", E.TRAJECTORY: "LineStrips3D", E.BASE_PATH: "LineStrips3D", E.ARM_PATH: "LineStrips3D",
    E.TARGET: "Points3D", E.TRUTH_TARGET: "Points3D", E.TEXT_STEP: "TextDocument", E.TEXT_PROMPT: "TextDocument",
    E.TEXT_ANSWER: "TextDocument", E.TEXT_REASONING: "TextDocument", E.TEXT_SUMMARIZATION: "TextDocument",
    E.TEXT_RECORD: "TextDocument",
}


def rgba(rgb: tuple[int, int, int]) -> int:
    """Rerun's packed 0xRRGGBBAA colour."""
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


@pytest.fixture(scope="module")
def exported(synthetic_log: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """The synthetic log viewed with the default output (LOG.rrd next to the log)."""
    log = tmp_path_factory.mktemp("view") / "episode.mcap"
    shutil.copy(synthetic_log, log)
    proc = run_owmm("view", str(log))
    assert proc.returncode == 0, proc.stderr
    return log, log.with_suffix(".rrd"), proc.stderr


@pytest.fixture(scope="module")
def rec(exported: tuple[Path, Path, str]) -> Recording:
    return read_rrd(exported[1])


@pytest.fixture(scope="module")
def steps(exported: tuple[Path, Path, str]) -> list:
    with EpisodeReader(exported[0]) as r:
        return list(r)


def test_default_output_and_one_warning_line(exported: tuple[Path, Path, str]) -> None:
    log, rrd, stderr = exported
    assert rrd.exists() and rrd.stat().st_size > 0
    assert not list(rrd.parent.glob("*.partial"))
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("owmm: warning:") and str(log) in lines[0]
    # latency_s is null in every step (an oracle answers in no time): nothing missing there
    assert "model latency" not in lines[0]
    for part in ("occupancy map", "object/goal positions"):
        assert part in lines[0]
    for shown in ("head camera", "joint states", "scene frames", "robot model"):
        assert shown not in lines[0]


def test_same_log_same_content(exported: tuple[Path, Path, str], rec: Recording, tmp_path: Path) -> None:
    log, first, _ = exported
    again = tmp_path / "again.rrd"
    proc = run_owmm("view", str(log), "--save", str(again))
    assert proc.returncode == 0, proc.stderr
    cmp = rrd_compare(first, again)
    assert cmp.returncode == 0, cmp.stdout + cmp.stderr
    assert content(read_rrd(again)) == content(rec)
    assert read_rrd(again).recording_id == rec.recording_id


def test_the_chunks_do_not_depend_on_the_machine_s_speed(exported: tuple[Path, Path, str], tmp_path: Path) -> None:
    """The SDK's micro-batcher flushes on a timer by default; an export flushing every row at
    once (as a stalled, busy machine's timer would cut them) still compares equal."""
    log, first, _ = exported
    hurried = tmp_path / "hurried.rrd"
    proc = run_owmm("view", str(log), "--save", str(hurried),
                    env={"RERUN_FLUSH_TICK_SECS": "0.000001", "RERUN_FLUSH_NUM_ROWS": "1"})
    assert proc.returncode == 0, proc.stderr
    cmp = rrd_compare(first, hurried)
    assert cmp.returncode == 0, cmp.stdout[-2000:] + cmp.stderr[-2000:]


def test_another_log_compares_different(exported: tuple[Path, Path, str], tmp_path: Path) -> None:
    """`rerun rrd compare` can fail: a recording of other content is told apart."""
    other = tmp_path / "sample.rrd"
    proc = run_owmm("view", str(SAMPLE), "--save", str(other))
    assert proc.returncode == 0, proc.stderr
    rrd_verify(other)
    assert rrd_compare(exported[1], other).returncode != 0


def test_recording_identity_and_timelines(rec: Recording, exported: tuple[Path, Path, str]) -> None:
    assert rec.application_id == "owmm"
    assert rec.recording_id == "synth-7"              # the episode id
    assert rec.timelines == {"step", "sim_time"}     # no wall-clock log_time
    assert {"/viewport", "/time_panel"} <= rec.blueprint_entities
    assert any(p.startswith("/view/") for p in rec.blueprint_entities)
    # the recording's properties: its name, and the episode's facts
    assert rec["/__properties"].column("RecordingInfo:name", static=True) == [["synth-7"]]
    with EpisodeReader(exported[0]) as r:
        assert rec["/__properties/episode"].column("task", static=True) == [[r.episode.task]]
        assert rec["/__properties/episode"].column("seed", static=True) == [[r.episode.seed]]


def test_one_row_per_step_on_both_timelines(rec: Recording, steps: list) -> None:
    n = len(steps)
    for path, archetype in PER_STEP.items():
        rows = rec[path]
        assert archetype in rows.archetypes, (path, rows.archetypes)
        assert [t for t, _ in rows.rows_on("step")] == list(range(n)), path
        assert len(rows.rows_on("sim_time")) == n, path
    rgb_times = [t for t, _ in rec[E.EGO_RGB].rows_on("sim_time")]
    assert rgb_times == [s.rgb_stamp_ns for s in steps]


def test_camera_pinhole_pose_and_images(rec: Recording, steps: list) -> None:
    ego = rec[E.EGO]
    assert {"Pinhole", "Transform3D"} <= ego.archetypes
    k = steps[0].intrinsics
    [first] = ego.column("Pinhole:resolution")[:1]
    assert first == [[float(k.width), float(k.height)]]
    translations = [v[0] for _, v in ego.rows_on("step", "Transform3D:translation")]
    np.testing.assert_allclose(translations, [s.camera_pose[:3, 3] for s in steps])
    blobs = [bytes(v[0]) for _, v in rec[E.EGO_RGB].rows_on("step", "EncodedImage:blob")]
    assert blobs == [s.rgb_bytes for s in steps]          # the bytes the model saw, untouched
    fmt = rec[E.EGO_DEPTH].column("DepthImage:format")[0][0]
    assert (fmt["width"], fmt["height"]) == (k.width, k.height)
    assert rec[E.EGO_DEPTH].column("DepthImage:meter")[0] == [1000.0]   # 16UC1 millimetres, passed through


def test_action_boxes_targets_and_truth(rec: Recording, steps: list) -> None:
    has_box = [s.action.get("box") is not None for s in steps]
    boxes = rec[E.EGO_ACTION].rows_on("step", "Boxes2D:centers")
    assert [bool(v) for _, v in boxes] == has_box          # no box lingers onto a search step
    k = steps[0].intrinsics
    for (_, centre), s in zip(boxes, steps, strict=True):
        if centre:
            x1, y1, x2, y2 = s.action["box"]
            np.testing.assert_allclose(centre[0], [(x1 + x2) / 2000 * k.width, (y1 + y2) / 2000 * k.height])
    labels = [v[0] for _, v in rec[E.EGO_ACTION].rows_on("step", "Boxes2D:labels") if v]
    assert labels == [s.action["kind"] for s in steps if s.action.get("box") is not None]
    pixels = [v for _, v in rec[E.EGO_TARGET].rows_on("step", "Points2D:positions")]
    assert [bool(p) for p in pixels] == [bool((s.action.get("target") or {}).get("pixel")) for s in steps]
    targets = [v for _, v in rec[E.TARGET].rows_on("step", "Points3D:positions")]
    for p, s in zip(targets, steps, strict=True):
        assert bool(p) == (s.target is not None)
        if p:
            np.testing.assert_allclose(p[0], s.target)
    truth = [v for _, v in rec[E.EGO_TRUTH].rows_on("step", "Boxes2D:centers")]
    assert [bool(v) for v in truth] == [s.ground_truth.box is not None for s in steps]


def test_scene_frames_frustums_and_retrieval(rec: Recording, steps: list, exported: tuple[Path, Path, str]) -> None:
    with EpisodeReader(exported[0]) as r:
        frames = r.scene_frames
    assert len(frames) == 8
    for f in frames:
        frame = rec[E.scene_frame(f.index)]
        assert {"Pinhole", "Transform3D"} <= frame.archetypes
        np.testing.assert_allclose(frame.column("Transform3D:translation", static=True)[0][0], f.pose[:3, 3])
        assert bytes(rec[E.scene_image(f.index)].column("EncodedImage:blob", static=True)[0][0]) == f.data
    for i, s in enumerate(steps):
        picked = s.action.get("frame") if s.action.get("kind") == "search_scene_frame" else None
        for f in frames:
            marks = rec[E.scene_retrieved(f.index)].rows_on("step", "Boxes2D:centers")
            assert bool(marks[i][1]) == (f.index == picked), (i, f.index)
            colour = rec[E.scene_frame(f.index)].rows_on("step", "Pinhole:color")[i][1]
            assert colour == [rgba(LOGGED if f.index == picked else NEUTRAL)], (i, f.index)
    search_steps = [i for i, s in enumerate(steps) if s.action.get("kind") == "search_scene_frame"]
    assert search_steps, "the synthetic episode searches"


def test_world_paths_and_trajectory(rec: Recording, steps: list) -> None:
    strips = rec[E.BASE_PATH].rows_on("step", "LineStrips3D:strips")
    for (_, v), s in zip(strips, steps, strict=True):
        np.testing.assert_allclose(v[0], [p[:3, 3] for p in s.path])
    arm = [bool(v) for _, v in rec[E.ARM_PATH].rows_on("step", "LineStrips3D:strips")]
    assert arm == [s.arm_trajectory is not None for s in steps]
    trajectory = [v[0] for _, v in rec[E.TRAJECTORY].rows_on("step", "LineStrips3D:strips")]
    for i in range(1, len(trajectory)):           # each step's segment starts where the last one ended
        np.testing.assert_allclose(trajectory[i][0], trajectory[i - 1][-1])
    assert rec[E.WORLD].column("ViewCoordinates:xyz", static=True)


def test_robot_model_mount_and_joints(rec: Recording, steps: list) -> None:
    geometry = [p for p in rec.entities if p.startswith(E.ROBOT_MODEL + "/visual_geometries/")]
    assert geometry and not any("collision" in p for p in rec.entities)
    assert rec[E.ROBOT_MODEL].column("CoordinateFrame:frame", static=True) == [[FRAME_PREFIX + "base_link"]]
    mount = rec[E.ROBOT_MOUNT]
    assert mount.column("Transform3D:parent_frame", static=True) == [[f"tf#{E.ROBOT}"]]
    assert mount.column("Transform3D:child_frame", static=True) == [[FRAME_PREFIX + "base_link"]]
    base = [v[0] for _, v in rec[E.ROBOT].rows_on("step", "Transform3D:translation")]
    np.testing.assert_allclose(base, [s.base_pose[:3, 3] for s in steps])
    joints = rec[E.ROBOT_JOINTS]
    named = set(steps[0].joint_state.names)
    per_step = [t for t, _ in joints.rows_on("step")]
    assert len(per_step) == len(steps) * len(named)          # one row per joint at each view
    children = {c[0] for c in joints.column("Transform3D:child_frame")}
    assert children == {FRAME_PREFIX + n.replace("_joint", "_link") for n in named}
    samples = sum(len(s.joint_states) for s in steps)
    assert len(joints.rows_on("sim_time")) == (samples + len(steps)) * len(named)
    assert rec[E.ROBOT_STATIC_JOINTS].column("Transform3D:child_frame", static=True)


def test_text_documents(rec: Recording, steps: list) -> None:
    answers = [v[0] for _, v in rec[E.TEXT_ANSWER].rows_on("step", "TextDocument:text")]
    assert answers == [s.response for s in steps]
    reasoning = [v[0] for _, v in rec[E.TEXT_REASONING].rows_on("step", "TextDocument:text")]
    assert reasoning == [s.action["reasoning"] for s in steps]
    prompt = rec[E.TEXT_PROMPT].rows_on("step", "TextDocument:text")[0][1][0]
    assert steps[0].request["task"] in prompt and "<Image-9>" in prompt
    summary = [v[0] for _, v in rec[E.TEXT_STEP].rows_on("step", "TextDocument:text")]
    for text, s in zip(summary, steps, strict=True):
        assert f"Step {s.index}" in text and s.action["kind"] in text
    assert rec[E.TEXT_TASK].column("TextDocument:text", static=True)[0][0].count(steps[0].request["task"]) == 1


def test_scalars_scores(rec: Recording, steps: list) -> None:
    decision = rec[E.metric("logged", "decision", True)]
    assert "Scalars" in decision.archetypes
    assert [v[0] for _, v in decision.rows_on("step", "Scalars:scalars")] == [1.0] * len(steps)
    grounding = rec[E.metric("logged", "grounding", True)].rows_on("step", "Scalars:scalars")
    assert [t for t, _ in grounding] == [s.index for s in steps if s.ground_truth.box is not None]
    assert all(v[0] == pytest.approx(1.0) for _, v in grounding)      # the oracle answer is the truth
    retrieval = rec[E.metric("logged", "retrieval", True)].rows_on("step", "Scalars:scalars")
    assert [t for t, _ in retrieval] == [s.index for s in steps if s.ground_truth.action == "search_scene_frame"]
    distance = rec[E.metric("logged", "distance", False)].rows_on("step", "Scalars:scalars")
    assert all(math.isclose(v[0], 0.0, abs_tol=1e-9) for _, v in distance)
    assert E.LATENCY not in rec.entities                  # synthetic steps carry no latency


def test_empty_rows_clear(rec: Recording) -> None:
    counts = lengths(rec[E.EGO_ACTION].column("Boxes2D:centers"))
    assert 0 in counts and set(counts) <= {0, 1}


def test_topics_in_the_contract_are_all_used(rec: Recording) -> None:
    """Every per-step contract topic of the synthetic log shows up somewhere."""
    shown = {contract.RGB: E.EGO_RGB, contract.DEPTH: E.EGO_DEPTH, contract.CAMERA_INFO: E.EGO,
             contract.PATH: E.BASE_PATH, contract.ARM_TRAJECTORY: E.ARM_PATH, contract.TARGET: E.TARGET,
             contract.RESPONSE: E.TEXT_ANSWER, contract.REQUEST: E.TEXT_PROMPT, contract.STEP: E.TEXT_RECORD,
             contract.JOINT_STATES: E.ROBOT_JOINTS, contract.TF: E.ROBOT}
    assert all(path in rec.entities for path in shown.values())


@pytest.mark.slow
def test_twenty_exports_two_at_a_time_all_compare_equal(tmp_path: Path) -> None:
    """Two `owmm view --save` of the sample log at once load the machine as a busy CI does
    (with the SDK's timed flushes, 11 of 11 such pairs differed); every file has the first
    one's content, chunk for chunk (plain `rerun rrd compare`, no --unordered)."""
    from concurrent.futures import ThreadPoolExecutor

    def export(i: int) -> Path:
        out = tmp_path / f"e{i:02d}.rrd"
        proc = run_owmm("view", str(SAMPLE), "--save", str(out))
        assert proc.returncode == 0, proc.stderr
        return out
    with ThreadPoolExecutor(max_workers=2) as pool:
        first, *others = list(pool.map(export, range(20)))
    for f in others:
        cmp = rrd_compare(first, f)
        assert cmp.returncode == 0, (f.name, cmp.stdout[-1500:] + cmp.stderr[-1500:])

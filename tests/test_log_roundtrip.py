"""Writer → reader round trips: what goes in comes out, through the real MCAP file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from owmm_logs import contract
from owmm_logs.episode import EpisodeInfo
from owmm_logs.errors import StepIndexError, WriterError
from owmm_logs.geometry import Intrinsics, Transform, make_transform, planar_pose
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter

INFO = EpisodeInfo(episode_id="ep-1", task="Move the red apple from the oak table to the white sofa.",
                   scene="s1", split="test", seed=3, source="synthetic")


def _png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return buf.tobytes()


text = st.text(max_size=200)
finite = st.floats(-1e3, 1e3, allow_nan=False)
step_strategy = st.fixed_dictionaries({
    "h": st.integers(2, 24), "w": st.integers(2, 24), "seed": st.integers(0, 2**31),
    "mm": st.booleans(), "response": text, "note": text,
    "xyz": st.tuples(finite, finite, finite), "yaw": st.floats(-math.pi, math.pi),
    "fov": st.floats(30, 120), "joints": st.lists(finite, min_size=1, max_size=12),
    "gap": st.integers(1, 10**9), "dur": st.integers(0, 10**9),
})


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(steps=st.lists(step_strategy, min_size=1, max_size=5), n_frames=st.integers(0, 3))
def test_round_trip(tmp_path: Path, steps: list[dict], n_frames: int) -> None:
    path = tmp_path / "rt.mcap"
    expected = []
    frames = []
    t = 1000
    with EpisodeWriter(path, INFO) as w:
        for i in range(1, n_frames + 1):
            rgb = np.full((4, 5, 3), i * 20, np.uint8)
            pose = make_transform((i, -i, 1.0), (0.0, 0.0, math.sin(i / 2), math.cos(i / 2)))
            frames.append((i, _png(rgb), pose))
            w.add_scene_frame(i, frames[-1][1], "png", pose, t)
        for k, s in enumerate(steps):
            t += s["gap"]
            rng = np.random.default_rng(s["seed"])
            rgb = rng.integers(0, 256, (s["h"], s["w"], 3), dtype=np.uint8)
            depth = (rng.integers(0, 5000, (s["h"], s["w"])).astype(np.uint16) if s["mm"]
                     else rng.uniform(0, 5, (s["h"], s["w"])).astype(np.float32))
            intr = Intrinsics.from_fov(s["w"], s["h"], s["fov"])
            base = planar_pose(s["xyz"][0], s["xyz"][1], s["yaw"])
            names = [f"j{j}" for j in range(len(s["joints"]))]
            req = {"schema": contract.REQUEST_SCHEMA, "step": k, "note": s["note"]}
            act = {"schema": contract.ACTION_SCHEMA, "step": k, "valid": True}
            with w.begin_step(t) as sw:
                png = _png(rgb)
                sw.camera(t, png, "png", depth, intr)
                sw.tf(t, [Transform("map", "odom", np.eye(4)), Transform("odom", "base_link", base),
                          Transform("base_link", contract.CAMERA_FRAME, make_transform((0, 0, 1.2)))])
                sw.joint_state(t, names, s["joints"])
                sw.request(t, req)
                sw.response(t, s["response"])
                sw.action(t, act)
                sw.path(t, [base, base @ make_transform((1, 0, 0))])
                sw.target(t, s["xyz"])
                sw.end(t + s["dur"], model="m", outcome="ok", ground_truth=None, note=s["note"])
            expected.append((png, rgb, depth, intr, base, names, req, act, s, t, t + s["dur"]))
            t += s["dur"]
        w.set_result("success", metrics={"x": 1.5})

    with EpisodeReader(path) as r:
        assert r.episode == INFO
        assert len(r) == len(steps)
        assert [(f.index, f.data) for f in r.scene_frames] == [(i, d) for i, d, _ in frames]
        for f, (_, _, pose) in zip(r.scene_frames, frames):
            np.testing.assert_allclose(f.pose, pose, atol=1e-9)
        assert r.result is not None
        assert r.result["outcome"] == "success" and r.result["metrics"] == {"x": 1.5}
        seq = list(r)
        assert len(seq) == len(steps)
        for k, step in enumerate(seq):
            for got in (step, r.step(k)):
                png, rgb, depth, intr, base, names, req, act, s, start, end = expected[k]
                assert got.index == k and got.start_ns == start and got.end_ns == end
                assert got.rgb_bytes == png
                np.testing.assert_array_equal(got.rgb, rgb)
                want_depth = depth.astype(np.float32) * np.float32(0.001) if s["mm"] else depth
                np.testing.assert_array_equal(got.depth, want_depth)
                assert got.intrinsics == intr
                assert got.base_pose is not None and got.camera_pose is not None and got.joint_state is not None
                np.testing.assert_allclose(got.base_pose, base, atol=1e-9)
                np.testing.assert_allclose(got.camera_pose, base @ make_transform((0, 0, 1.2)), atol=1e-9)
                assert list(got.joint_state.names) == names
                np.testing.assert_array_equal(got.joint_state.positions, s["joints"])
                assert got.request == req and got.action == act and got.response == s["response"]
                assert got.record["note"] == s["note"] and got.model == "m"
                assert len(got.path) == 2
                assert got.target == pytest.approx(s["xyz"])


def test_step_random_access_and_bounds(synthetic_log: Path) -> None:
    with EpisodeReader(synthetic_log) as r:
        n = len(r)
        assert n == 8
        assert r.step(-1).index == n - 1
        assert r[3].record == list(r)[3].record
        with pytest.raises(StepIndexError):
            r.step(n)


def test_writer_rejects_time_going_back(tmp_path: Path) -> None:
    with EpisodeWriter(tmp_path / "x.mcap", INFO) as w:
        with w.begin_step(100) as s:
            s.response(150, "a")
            s.end(200)
        with pytest.raises(WriterError, match="not after the previous step"):
            w.begin_step(200)
        s = w.begin_step(201)
        with pytest.raises(WriterError, match="before the step's start"):
            s.response(150, "b")
        s.abort()


def test_aborted_step_leaves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    with EpisodeWriter(path, INFO) as w:
        with pytest.raises(RuntimeError):
            with w.begin_step(10) as s:
                s.response(10, "kept?")
                raise RuntimeError("planner exploded")
        with w.begin_step(20) as s:
            s.response(20, "second")
    with EpisodeReader(path) as r:
        assert len(r) == 1
        assert r.step(0).response == "second"
        assert all(m.topic != contract.RESPONSE or m.log_time == 20 for m in r.iter_raw())


def test_exception_in_episode_still_closes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "e.mcap"
    with pytest.raises(ValueError):
        with EpisodeWriter(path, INFO) as w:
            with w.begin_step(10) as s:
                s.response(10, "one")
            raise ValueError("model server went away")
    with EpisodeReader(path) as r:
        assert len(r) == 1
        assert r.result is not None
        assert r.result["outcome"] == "error"
        assert "model server went away" in r.result["reason"]


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    spec = SyntheticSpec(seed=11, steps=4, width=64, height=64)
    a = write_synthetic_episode(tmp_path / "a.mcap", spec).read_bytes()
    b = write_synthetic_episode(tmp_path / "b.mcap", spec).read_bytes()
    c = write_synthetic_episode(tmp_path / "c.mcap", SyntheticSpec(seed=12, steps=4, width=64, height=64)).read_bytes()
    assert a == b
    assert a != c


def test_metadata_and_json_payloads(synthetic_log: Path) -> None:
    with EpisodeReader(synthetic_log) as r:
        md = r.metadata[contract.EPISODE_METADATA]
        assert all(k in md for k in contract.EPISODE_REQUIRED_KEYS)
        idx = json.loads(r.metadata[contract.INDEX_METADATA]["steps"])
        assert [tuple(x) for x in idx] == [(s.start_ns, s.end_ns) for s in r]
        for s in r:
            assert s.request is not None
            assert s.request["schema"] == contract.REQUEST_SCHEMA
            assert s.ground_truth is not None


def test_null_writer_offers_the_writer_interface() -> None:
    """A source written against EpisodeWriter runs unchanged with the null sink."""
    from owmm_logs.writer import NullEpisodeWriter
    public = {n for n in dir(EpisodeWriter) if not n.startswith("_")}
    missing = {n for n in public if not hasattr(NullEpisodeWriter, n)}
    assert not missing, missing
    with NullEpisodeWriter() as w:
        with w.begin_step(5) as s:
            s.response(7, "x")
        with pytest.raises(WriterError):
            w.begin_step(7)
        assert w.steps_written == 1

"""The pieces of `owmm view`: kinematics against Rerun's own URDF maths, the CDR image
views against a full decode, rows sent through rr.send_columns and read back, the
recording and blueprint ids, helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.urdf import UrdfTree

from owmm_logs import contract, rosmsg
from owmm_logs.cdr import compressed_image_view, image_view
from owmm_logs.geometry import make_transform
from replayers.view import default_blueprint, find_urdf
from replayers.view.blueprint import nodes
from replayers.view.camera import media_type
from replayers.view.columns import Series, Timelines
from replayers.view.ids import recording_id_for
from replayers.view.kinematics import Chain, JointModel, joint_transforms
from replayers.view.text import prompt_text
from tests.view_support import lengths, read_rrd

URDF = find_urdf()
needs_urdf = pytest.mark.skipif(URDF is None, reason="no fetch.urdf in this checkout")


def _rerun_matrix(joint: object, value: float) -> np.ndarray:
    t = joint.compute_transform(value, clamp=False)  # type: ignore[attr-defined]  # a rerun URDF joint (typed object here: rerun is imported lazily)
    xyz = t.translation.as_arrow_array().to_pylist()[0]
    q = t.quaternion.as_arrow_array().to_pylist()[0]
    return make_transform(xyz, q)


@needs_urdf
def test_joint_transforms_match_rerun() -> None:
    assert URDF is not None       # needs_urdf skips the test otherwise
    tree = UrdfTree.from_file_path(URDF)
    values = [-1.2, -0.3, 0.0, 0.17, 0.9]
    checked = 0
    for joint in tree.joints():
        model = JointModel.of(joint)
        t, q = joint_transforms(model, values)
        for i, v in enumerate(values):
            np.testing.assert_allclose(make_transform(t[i], q[i]), _rerun_matrix(joint, v), atol=1e-6)
        checked += model.movable
    assert checked >= 10


@needs_urdf
def test_gripper_chain_matches_rerun() -> None:
    assert URDF is not None       # needs_urdf skips the test otherwise
    tree = UrdfTree.from_file_path(URDF)
    joints = [JointModel.of(j) for j in tree.joints()]
    chain = Chain.to_end_effector(joints, ["shoulder_pan_joint"])
    assert chain is not None and chain.tip == "gripper_link"
    values = {j.name: 0.1 * (k + 1) for k, j in enumerate(chain.joints)}
    expected = np.eye(4)
    for j in chain.joints:
        expected = expected @ _rerun_matrix(tree.get_joint_by_name(j.name), values.get(j.name, 0.0))
    np.testing.assert_allclose(chain.poses([values])[0], expected, atol=1e-6)


def test_cdr_views_match_a_full_decode() -> None:
    png = b"\x89PNG\r\n\x1a\n" + bytes(range(200))
    msg = rosmsg.compressed_image(123_456_789_012, "cam_frame", "png", png)
    v = compressed_image_view(bytes(rosmsg.serialize(msg, "sensor_msgs/msg/CompressedImage")))
    assert v is not None and (v.stamp_ns, v.frame_id, v.format, bytes(v.data)) == (123_456_789_012, "cam_frame",
                                                                                  "png", png)
    for depth in (np.arange(12, dtype=np.uint16).reshape(3, 4), np.linspace(0, 2, 12, dtype=np.float32).reshape(3, 4)):
        img = rosmsg.depth_image(5, "d", depth)
        view = image_view(bytes(rosmsg.serialize(img, "sensor_msgs/msg/Image")))
        assert view is not None
        assert (view.height, view.width, view.encoding, view.step) == (3, 4, img.encoding, img.step)
        assert bytes(view.data) == depth.tobytes()
    assert compressed_image_view(b"\x00\x00" + b"\x00" * 40) is None        # big-endian CDR: not handled here
    assert image_view(b"\x00\x01\x00\x00\x01") is None                       # truncated


def test_recording_ids() -> None:
    assert recording_id_for("ep-1") == "ep-1"
    assert recording_id_for("ep-1", "m") == "ep-1+replay:m" != recording_id_for("ep-1", "n")


@pytest.mark.parametrize("first_ns", [0, 1_700_000_000 * 1_000_000_000])
def test_series_rows_clears_and_timelines_read_back(first_ns: int, tmp_path: Path) -> None:
    """A `Series` through rr.send_columns: one row per add, empty rows clear, the step and
    sim_time columns as given (a duration timeline, or a timestamp one for epoch stamps)."""
    timelines = Timelines(first_ns)
    s = Series("/boxes", rr.Boxes2D, fields=("centers", "half_sizes"))
    s.add(0, first_ns + 10, 2, centers=[[1, 2], [3, 4]], half_sizes=[[1, 1], [2, 2]])
    s.clear(1, first_ns + 20)
    s.add(2, first_ns + 30, 1, centers=[[5, 6]], half_sizes=[[3, 3]])
    with pytest.raises(ValueError, match="3 values for 2 instances"):
        s.add(3, first_ns + 40, 2, centers=[[0, 0]] * 3, half_sizes=[[0, 0]] * 2)
    chunk = s.drain(timelines)
    assert chunk is not None and s.drain(timelines) is None      # drained: starts over
    out = tmp_path / "series.rrd"
    rec = rr.RecordingStream("owmm-test", recording_id="series", send_properties=False)
    rec.save(out)
    chunk.send(rec)
    Timelines.static("/static", rr.TextDocument("hello")).send(rec)
    rec.flush()
    rec.disconnect()
    got = read_rrd(out)
    rows = got["/boxes"]
    assert lengths(rows.column("Boxes2D:centers")) == [2, 0, 1]
    assert rows.column("Boxes2D:centers")[2] == [[5.0, 6.0]]
    assert rows.column("step") == [0, 1, 2]
    sim = [b.column("sim_time") for b in rows.batches]
    assert all(pa.types.is_timestamp(c.type) == (first_ns > 0) for c in sim)
    times = [v for c in sim for v in c.cast(pa.int64()).to_pylist()]
    assert [t - first_ns for t in times] == [10, 20, 30]
    assert got["/static"].column("TextDocument:text", static=True) == [["hello"]]


def test_blueprint_ids_follow_the_seed() -> None:
    def ids(seed: str) -> list[str]:
        bp = default_blueprint([1, 2], "m", seed=seed)
        return [str(n.id) for n in nodes(bp.root_container)]
    assert ids("ep-1") == ids("ep-1") != ids("ep-2")
    assert len(set(ids("ep-1"))) == len(ids("ep-1"))


def test_helpers() -> None:
    assert media_type("png", b"\x89PNG") == "image/png"
    assert media_type("rgb8; jpeg compressed bgr8", b"\xff\xd8\xff") == "image/jpeg"
    assert media_type("", b"\xff\xd8\xff") == "image/jpeg"
    record = {"parts": [{"type": "text", "text": "Look at "}, {"type": "image", "image": 1},
                        {"type": "text", "text": " now."}],
              "images": [{"index": 1}, {"index": 9}]}
    assert prompt_text(record) == "Look at <Image-9> now."
    assert prompt_text(None) is None and prompt_text({"parts": "x"}) is None
    assert contract.REPLAY_ACTION.startswith(contract.REPLAY_PREFIX)

"""The pieces of `owmm view`: kinematics against Rerun's own URDF maths, the CDR image
views against a full decode, deterministic ids, the store-id canonicalisation, helpers."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import Chunk
from rerun.urdf import UrdfTree

from owmm_logs import contract, rosmsg
from owmm_logs.cdr import compressed_image_view, image_view
from owmm_logs.geometry import make_transform
from replayers.view import FileSink, export, find_urdf
from replayers.view.camera import media_type
from replayers.view.components import blob_array
from replayers.view.ids import IdSource, recording_id_for
from replayers.view.kinematics import Chain, JointModel, joint_transforms
from replayers.view.errors import RrdLayoutError
from replayers.view.rrdfile import canonicalise_store_ids
from replayers.view.text import prompt_text
from tests.view_support import RERUN

URDF = find_urdf()
needs_urdf = pytest.mark.skipif(URDF is None, reason="no fetch.urdf in this checkout")


def _rerun_matrix(joint: object, value: float) -> np.ndarray:
    t = joint.compute_transform(value, clamp=False)  # type: ignore[attr-defined]
    xyz = t.translation.as_arrow_array().to_pylist()[0]
    q = t.quaternion.as_arrow_array().to_pylist()[0]
    return make_transform(xyz, q)


@needs_urdf
def test_joint_transforms_match_rerun() -> None:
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


def test_blob_array_is_rerun_blob() -> None:
    arr = blob_array([b"abc", np.arange(4, dtype=np.uint8), b""])
    assert arr.type == rr.components.BlobBatch._ARROW_DATATYPE
    assert arr.to_pylist() == [[97, 98, 99], [0, 1, 2, 3], []]


def test_ids_are_deterministic_and_increasing() -> None:
    def make() -> list[Any]:
        ids = IdSource("ep-1")
        return [ids.stamp(Chunk.from_columns("/a", indexes=[rr.TimeColumn("step", sequence=[0, 1, 2])],
                                             columns=rr.Scalars.columns(scalars=[1.0, 2.0, 3.0]))._internal)
                for _ in range(2)]
    a, b = make(), make()
    assert [c.id for c in a] == [c.id for c in b]
    rows = [r for c in a for r in c.to_record_batch().column(0).to_pylist()]
    assert rows == sorted(rows) and len(set(rows)) == len(rows)
    assert a[0].to_record_batch().column("Scalars:scalars").to_pylist() == [[1.0], [2.0], [3.0]]
    assert IdSource("ep-2").time != IdSource("ep-1").time
    assert recording_id_for("ep-1") == "ep-1" and recording_id_for("ep-1", "m") != "ep-1"


def test_canonicalise_refuses_an_unknown_layout(tmp_path: Path) -> None:
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"NOPE" + bytes(64))
    with pytest.raises(RrdLayoutError):
        canonicalise_store_ids(junk, "x")


def test_footer_option_gives_a_verifiable_file(synthetic_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "with_footer.rrd"
    export(synthetic_log, FileSink(out, footer=True))
    proc = subprocess.run([str(RERUN), "rrd", "verify", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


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


def test_saving_does_not_load_the_sdks_python_layer(synthetic_log: Path, tmp_path: Path) -> None:
    """`owmm view --save` builds its chunks with pyarrow and talks to rerun-sdk's native
    layer only: the SDK's Python classes (half a second to import) stay unloaded."""
    out = tmp_path / "v.rrd"
    code = ("import runpy, sys\n"
            f"sys.argv = ['owmm', 'view', {str(synthetic_log)!r}, '--save', {str(out)!r}]\n"
            "try:\n    runpy.run_module('owmm_cli', run_name='__main__')\n"
            "except SystemExit as e:\n    assert not e.code, e.code\n"
            "print(sorted(m for m in sys.modules if m == 'rerun' or m.startswith('rerun.')))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()
    assert proc.stdout.strip().splitlines()[-1] == "[]"

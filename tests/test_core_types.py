"""What the typing of the core (`owmm_logs`) rests on at run time: the `cdr` message classes
are field-less subclasses of their NamedTuples (see `owmm_logs/cdr/messages.py`), the pose
reads of the hand decoder, the null step writer, and the writer's choice of URDF."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from owmm_logs import cdr, contract, rosmsg
from owmm_logs.data import FETCH_URDF
from owmm_logs.episode import EpisodeInfo
from owmm_logs.geometry import Transform, make_transform
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter, NullEpisodeWriter


def _instance(cls: type[cdr.Message]) -> cdr.Message:
    return cls._make(range(len(cls._fields)))


@pytest.mark.parametrize("cls", cdr.MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_a_message_class_is_a_plain_tuple_named_after_its_type(cls: type[cdr.Message]) -> None:
    msg = _instance(cls)
    assert type(msg) is cls and isinstance(msg, tuple)
    assert msg.__msgtype__ == cls.__msgtype__ and cls.__msgtype__.endswith("/" + cls.__name__)
    assert "__msgtype__" not in cls._fields
    assert not hasattr(msg, "__dict__")              # no per-instance storage beyond the tuple
    assert repr(msg).startswith(f"{cls.__name__}(")
    assert type(msg._replace()) is cls and msg._replace() == msg


def test_decoded_messages_are_the_public_classes() -> None:
    data = cdr.encode_joint_state(5, ["a", "b"], np.array([1.0, 2.0]), [3.0, 4.0])
    msg = cdr.decode(data, cdr.JointState.__msgtype__)
    assert type(msg) is cdr.JointState and type(msg.header) is cdr.Header
    assert type(msg.header.stamp) is cdr.Time
    assert msg.name == ["a", "b"] and msg.position.tolist() == [1.0, 2.0] and msg.velocity.tolist() == [3.0, 4.0]


def test_tf_poses_are_seven_floats_as_written() -> None:
    m = make_transform((1.0, -2.0, 0.5), (0.0, 0.0, np.sin(0.3), np.cos(0.3)))
    data = cdr.encode_tf_message(7, [Transform("map", "base_link", m)])
    poses = cdr.tf_poses(data)
    assert poses is not None and len(poses) == 1
    stamp, parent, child, pose = poses[0]
    assert (stamp, parent, child) == (7, "map", "base_link")
    assert len(pose) == 7 and all(type(v) is float for v in pose)
    np.testing.assert_allclose(make_transform(pose[:3], pose[3:]), m, atol=1e-12)
    tf = cdr.decode(data, cdr.TFMessage.__msgtype__)
    assert tf is not None
    t = tf.transforms[0].transform
    assert (*t.translation, *t.rotation) == pose


def test_the_null_step_writer_reports_to_its_null_writer() -> None:
    w = NullEpisodeWriter()
    with w.begin_step(10) as s:
        s.response(25, "x")
    s2 = w.begin_step(30)
    s2.abort()
    s3 = w.begin_step(40)
    s3.end(55)
    assert w.steps_written == 2 and w._steps == [(10, 25), (40, 55)]


def _urdf_of(tmp_path: Path, info: EpisodeInfo, urdf: str | bool) -> list[str]:
    path = tmp_path / f"{info.episode_id}.mcap"
    with EpisodeWriter(path, info, robot_description=urdf, decisions=False) as w:
        with w.begin_step(1) as s:
            s.response(2, "x")
    with EpisodeReader(path) as r:
        return [rosmsg.deserialize(m.data, "std_msgs/msg/String").data
                for m in r.episode_messages(contract.ROBOT_DESCRIPTION)]


@pytest.mark.parametrize(("robot", "source", "urdf", "latched"), [
    ("fetch", "sim", True, "fetch"), ("fetch", "replay", True, None), ("stretch", "sim", True, None),
    ("fetch", "sim", False, None), ("fetch", "sim", "", None), ("stretch", "replay", "<robot/>", "<robot/>"),
])
def test_the_writer_latches_the_urdf_it_is_given(tmp_path: Path, robot: str, source: str,
                                                 urdf: str | bool, latched: str | None) -> None:
    info = EpisodeInfo(episode_id="ep", task="t", scene="s", robot=robot, source=source)
    expected = [] if latched is None else [FETCH_URDF.read_text() if latched == "fetch" else latched]
    assert _urdf_of(tmp_path, info, urdf) == expected

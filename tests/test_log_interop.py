"""Third-party readers open our logs unchanged: rosbags, mcap_ros2, Rerun's MCAP import."""

from __future__ import annotations

import subprocess
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from owmm_logs import contract
from tests.conftest import console_tool


def test_rosbags_anyreader_deserialises_every_message(synthetic_log: Path) -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    counts: dict[str, int] = {}
    with AnyReader([synthetic_log], default_typestore=store) as reader:
        assert {c.topic for c in reader.connections} >= set(contract.required_topics("synthetic"))
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            assert msg is not None
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert counts[contract.STEP] == 8
    assert counts[contract.RGB] == 8


def test_mcap_ros2_decodes_every_message(synthetic_log: Path) -> None:
    n = 0
    with open(synthetic_log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None and summary.chunk_indexes
        statistics = summary.statistics
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert "offered_qos_profiles" in ch.metadata
            assert summary.schemas[ch.schema_id].encoding == "ros2msg"
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            assert decoded is not None
            if channel.topic == contract.CAMERA_INFO:
                assert decoded.width == 128 and len(decoded.k) == 9
            n += 1
    assert n == sum(statistics.channel_message_counts.values())


def _rerun_binary() -> str:
    return console_tool("rerun", "rerun-sdk")


def test_rerun_mcap_convert_keeps_images_depth_pinhole_transforms(synthetic_log: Path, tmp_path: Path) -> None:
    rrd = tmp_path / "out.rrd"
    rerun = _rerun_binary()
    subprocess.run([rerun, "mcap", "convert", str(synthetic_log), "-o", str(rrd)], check=True,
                   capture_output=True, timeout=120)
    printed = subprocess.run([rerun, "rrd", "print", str(rrd)], check=True, capture_output=True,
                             text=True, timeout=120).stdout
    for archetype in ("EncodedImage:blob", "DepthImage:buffer", "Pinhole:image_from_camera",
                      "Transform3D:translation"):
        assert archetype in printed, archetype
    assert f"{contract.RGB} - data columns: [CoordinateFrame:frame EncodedImage:blob]" in printed

"""Every message definition the writer embeds is a complete ros2msg text that rosbags'
ROS 2 type stores (Humble and Jazzy) take as their own, and mcap_ros2 parses; a type
store built from the embedded text alone decodes each logged message to what our own
decoders (`owmm_logs.cdr`) read from the same bytes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from owmm_logs import contract, rosmsg
from owmm_logs.check import ros2msg_decoder
from tests.conftest import REPO

SAMPLE = REPO / "sample_logs" / "demo_episode.mcap"


def writer_types() -> list[str]:
    """Every type the writer registers a schema for: the contract's topics and the replay layer."""
    return sorted({s.type for s in contract.TOPICS.values()} | set(contract.REPLAY_TOPICS.values()))


def embedded(log: Path) -> dict[str, str]:
    """schema name → the definition text a log embeds."""
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return {s.name: s.data.decode("utf-8") for s in summary.schemas.values()}


def test_the_logs_embed_what_the_writer_defines(synthetic_log: Path) -> None:
    with open(SAMPLE, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    sample_topics = {c.topic for c in summary.channels.values()}
    # The committed sample is what the writer writes today (`make sample-logs` regenerates it).
    assert {contract.ROBOT_DESCRIPTION, contract.ANNOTATIONS, contract.MARKERS, contract.EPISODE_TOPIC,
            contract.RESULT_TOPIC} <= sample_topics
    for log in (SAMPLE, synthetic_log):
        schemas = embedded(log)
        assert schemas and set(schemas) <= set(writer_types())
        for name, text in schemas.items():
            assert text == rosmsg.message_definition(name), name


@pytest.mark.parametrize("store", [Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY])
@pytest.mark.parametrize("typename", writer_types())
def test_rosbags_ros2_type_stores_take_every_schema_as_their_own(store: Stores, typename: str) -> None:
    text = rosmsg.message_definition(typename)
    parsed = get_types_from_msg(text, typename)
    nested = {ln[5:].strip() for ln in text.splitlines() if ln.startswith("MSG: ")}
    assert {t.replace("/msg/", "/") for t in parsed} >= nested      # every section parses
    ts = get_typestore(store)
    ts.register(parsed)        # raises when a definition differs from the distribution's own
    assert typename in ts.types
    ros2msg_decoder(typename, text)      # and mcap_ros2 (what Foxglove uses) parses it


def _same(ours: Any, theirs: Any, where: str) -> None:
    """Field by field: a type-store message (dataclass) against our decoder's value."""
    if hasattr(theirs, "__msgtype__"):
        names = [f for f in theirs.__dataclass_fields__ if not f.startswith("__")]
        for f in names:
            _same(getattr(ours, f), getattr(theirs, f), f"{where}.{f}")
    elif isinstance(theirs, np.ndarray):
        assert np.array_equal(np.asarray(ours), theirs), where
    elif isinstance(theirs, list):
        assert len(ours) == len(theirs), where
        for i, (a, b) in enumerate(zip(ours, theirs)):
            _same(a, b, f"{where}[{i}]")
    else:
        assert ours == theirs, where


@pytest.mark.parametrize("log_name", ["sample", "synthetic"])
def test_a_store_built_from_the_embedded_text_decodes_like_our_own(log_name: str, synthetic_log: Path) -> None:
    log = SAMPLE if log_name == "sample" else synthetic_log
    ts = get_typestore(Stores.EMPTY)
    for name, text in embedded(log).items():
        ts.register(get_types_from_msg(text, name))
    seen: set[str] = set()
    with open(log, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            assert schema is not None
            theirs = ts.deserialize_cdr(message.data, schema.name)
            _same(rosmsg.deserialize(message.data, schema.name), theirs, f"{channel.topic}@{message.log_time}")
            seen.add(channel.topic)
    assert {contract.EPISODE_TOPIC, contract.RESULT_TOPIC, contract.STEP} <= seen
